"""The run's figures and summary.json, and the table printed at the end of a run.

``run_figures`` rebuilds the figures from the messages (live, or from a bag: ``uavtrack bag analyze``
calls it too, so both give the same numbers); ``summarise`` adds how the run ended.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavtrack_core.metrics import position_errors, run_summary


@dataclass
class Outcome:
    """How a run ended: complete, or the reason it stopped and the node that stopped it."""

    complete: bool = False
    reason: str = ""
    failed_node: str | None = None


@dataclass
class RunRecord:
    """Everything summary.json is made of, once the run has stopped."""

    scenario: object
    outcome: Outcome
    wall_s: float
    children: list
    domain_id: int
    run_dir: Path
    collector: object | None
    recorded: bool
    removed_segments: list[str]
    bag_summary: object | None


def run_figures(scenario, collector) -> dict:
    """The figures of a run rebuilt from its messages: core metrics plus the base's counters."""
    steps_completed = max(collector.steps_completed, 0)
    figures = {"steps_completed": steps_completed, "position_rmse": None, "final_position_error": None,
               "nees_mean": None, "pcrlb_mean": None}
    if scenario.team.decentralized:
        from uavtrack_tools.run.team import team_figures
        return team_figures(scenario, collector)
    if steps_completed < 1:
        return figures
    if scenario.multi_target:
        figures.update(multi_figures(scenario, collector, steps_completed))
        return figures
    run = collector.run(steps_completed)
    core = run_summary(run, scenario)
    gaps = collector.steps_without_estimate(steps_completed)
    if gaps:                 # a realtime outage: the position figures over the steps with an estimate
        err = position_errors(run)[1:]
        err = err[np.isfinite(err)]
        core["position_rmse"] = float(np.sqrt(np.mean(err ** 2))) if err.size else None
        core["final_position_error"] = float(err[-1]) if err.size else None
        figures["steps_without_estimate"] = len(gaps)
    for key in ("position_rmse", "final_position_error", "nees_mean", "pcrlb_mean", "diverged"):
        figures[key] = core[key]
    values = collector.last_filter_values
    figures["missing_measurements"] = int(values.get("missing_total", 0))
    figures["late_measurements"] = int(values.get("late_total", 0))
    latency = collector.latency_ms[1:steps_completed + 1]
    latency = latency[latency > 0]
    if latency.size:
        figures["measurement_to_command_ms_p50"] = float(np.percentile(latency, 50))
        figures["measurement_to_command_ms_p99"] = float(np.percentile(latency, 99))
    figures["stale_uavs"] = {f"uav{i + 1}": k for i, k in sorted(collector.stale_seen.items())}
    return figures


def multi_figures(scenario, collector, steps: int) -> dict:
    """Many targets: ``multitarget.simulation.summary`` of the recorded truth and tracks. Its
    known-association bank is the offline run's of the same seed (``simulate_multi``): a lockstep run's
    echoes are the offline run's, so is the bank; a realtime run's may differ where echoes were missed.
    Also the base's counters and its plan + update time per step (``step_ms_median``)."""
    from uavtrack_core.multitarget.simulation import simulate_multi, summary
    from uavtrack_tools.run.monitor import multi_run

    offline = simulate_multi(scenario, steps=steps)
    figures = {k: v for k, v in summary(multi_run(collector, steps, offline.bank_states), scenario).items()
               if k not in ("controller", "seed", "steps")}
    values = collector.last_filter_values
    figures["missing_measurements"] = int(values.get("missing_total", 0))
    figures["late_measurements"] = int(values.get("late_total", 0))
    figures["stale_uavs"] = {f"uav{i + 1}": k for i, k in sorted(collector.stale_seen.items())}
    return figures


def _nodes(children) -> dict:
    """summary.json's ``nodes``: each process's pid and exit, and a respawned one's earlier processes."""
    nodes = {}
    for c in children:
        nodes[c.name] = {"pid": c.pid, "exit_code": c.poll(), "killed": c.killed}
        if c.previous:
            nodes[c.name]["previous_processes"] = [dataclasses.asdict(p) for p in c.previous]
            nodes[c.name]["restarts"] = c.restarts
    return nodes


def summarise(record: RunRecord) -> dict:
    """summary.json: the run's figures and how it ended."""
    sc, collector, wall = record.scenario, record.collector, record.wall_s
    steps_completed = max(collector.steps_completed, 0) if collector is not None else 0
    summary = {
        "complete": bool(record.outcome.complete),
        "reason": record.outcome.reason,
        "steps": sc.steps,
        "steps_completed": steps_completed,
        "controller": sc.controller,
        "architecture": sc.team.architecture,
        "seed": sc.seed,
        "uavs": sc.n_uavs,
        "mode": sc.mode,
        "rate": sc.rate,
        "dt": sc.dt,
        "domain_id": record.domain_id,
        "position_rmse": None,
        "final_position_error": None,
        "nees_mean": None,
        "pcrlb_mean": None,
        "wall_s": wall,
        "real_time_factor": steps_completed * sc.dt / wall if wall > 0 else None,
        "nodes": _nodes(record.children),
        "uav_processes": {c.name: [f"uav{i + 1}" for i in c.uavs] for c in record.children if c.uavs},
        "failed_node": record.outcome.failed_node,
        "removed_shm_segments": record.removed_segments,
        "params_file": "params.yaml",
        "logs": "logs/",
        "bag": "bag/" if record.recorded else None,
    }
    if collector is not None:
        summary.update(run_figures(sc, collector))
    if record.bag_summary is not None:
        summary["bag_message_counts"] = {t.name: t.message_count for t in record.bag_summary.topics}
    return summary


def _fmt(value, unit="", digits=2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def _target_rows(summary: dict) -> list[tuple[str, str]]:
    """The estimate's rows of the table: one target's errors, or many targets' GOSPA and labels."""
    if "gospa_mean" in summary:
        return [("targets", str(summary.get("targets", "-"))),
                ("GOSPA / OSPA (time-avg)", f"{_fmt(summary['gospa_mean'], ' m')} / {_fmt(summary['ospa_mean'], ' m')}"),
                ("GOSPA / known association", _fmt(summary["gospa_over_known_association"], "", 3)),
                ("worst target tracked", _fmt(summary["targets_tracked_fraction"], "", 3)),
                ("swaps / false tracks", f"{summary['track_swaps']} / {summary['false_tracks']}")]
    if summary.get("architecture") == "decentralized":
        per_uav = summary.get("per_uav_position_rmse") or []
        return [("links", summary.get("links", "-")),
                ("position RMSE (worst UAV)", _fmt(summary["position_rmse"], " m")),
                ("each UAV's RMSE", ", ".join(_fmt(v, " m") for v in per_uav) or "-"),
                ("final position error", _fmt(summary["final_position_error"], " m")),
                ("mean NEES (UAVs' mean)", _fmt(summary["nees_mean"])),
                ("spread of the estimates", _fmt(summary.get("estimate_spread_mean"), " m")),
                ("peer traffic per step", f"{_fmt(summary.get('peer_messages_per_step'), '', 1)} messages, "
                                          f"{_fmt(summary.get('peer_bytes_per_step'), ' B', 0)}")]
    return [("position RMSE", _fmt(summary["position_rmse"], " m")),
            ("final position error", _fmt(summary["final_position_error"], " m")),
            ("mean NEES (4 dof)", _fmt(summary["nees_mean"])),
            ("PCRLB (time-avg)", _fmt(summary["pcrlb_mean"], " m"))]


def print_summary(summary: dict, run_dir: Path) -> None:
    """The table at the end of a run."""
    rows = [
        ("complete", "yes" if summary["complete"] else f"no ({summary['reason']})"),
        ("controller / seed / UAVs", f"{summary['controller']} / {summary['seed']} / {summary['uavs']}"),
        ("mode", summary["mode"] + (f" x{summary['rate']:g}" if summary["mode"] == "realtime" else "")),
        ("steps completed", f"{summary['steps_completed']} of {summary['steps']}"),
        *(_target_rows(summary)),
        ("wall time", _fmt(summary["wall_s"], " s")),
        ("real-time factor", _fmt(summary["real_time_factor"], "x", 1)),
    ]
    if summary["mode"] == "realtime" and "missing_measurements" in summary:
        rows.append(("missing / late measurements",
                     f"{summary['missing_measurements']} / {summary['late_measurements']}"))
    if summary.get("fault_counts"):
        rows.append(("faults", ", ".join(f"{n} {kind}" for kind, n in summary["fault_counts"].items())))
        died = [f"{f['node']} {'during start-up' if f.get('during_startup') else 'after step ' + str(f['step'])} "
                f"(exit {f.get('exit_code')}): {f['action']}"
                for f in summary.get("faults", []) if f["kind"] == "node_died"]
        for line in died:
            rows.append(("node died", line))
    width = max(len(k) for k, _ in rows)
    print(f"uavtrack run: {run_dir}")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
