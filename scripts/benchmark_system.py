#!/usr/bin/env python3
"""System benchmark: the ROS 2 graph end to end, against the messaging limit (figures, not assertions).

For each team size N and process layout (``--uav-processes K``: K = N one process per UAV, K < N
fleet processes), in the same run and interleaved (``--repeat`` rounds, medians reported):

* the real system: ``run_system.py --uavs N --uav-processes K`` in lockstep, no plots: command to
  first estimate, loop steps/s (first to last estimate), CPU seconds per step for each process kind
  (sim, uav processes, base, orchestrator; total and per process), the peak of the RSS summed over
  every process;
* the bare loop (``scripts/bare_loop.py``): the same topics, types, QoS, per-step traffic, handshake,
  executor and process layout with no tracking work, no orchestrator and no recorder; the system's
  loop rate as a ratio of it.

Plus ``make run`` as a user runs it (N = 2, 900 steps, bag and plots): command to summary; and
realtime at N = 32, rate 10, 300 steps, once per round: missing and late measurements, p99 latency from
a step's last measurement to the next commands (publication times from the bag, and the base's own
arrival-based figure); medians, and each repetition's figures.

CPU and RSS come from /proc, sampled every 50 ms over the process tree (a process's CPU is its last
sample before it exits: up to 50 ms of it may be missed).

Usage: scripts/benchmark_system.py [--json OUT] [--repeat 3] [--sizes 2,8,32,64] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from uavtrack_core.files import write_json_atomic
from uavtrack_tools.ros.procfs import command_line, descendants

ROOT = Path(__file__).resolve().parents[1]

RUN_SYSTEM = ROOT / "scripts" / "run_system.py"
BARE_LOOP_TIMEOUT_S = 300.0
BARE_LOOP = ROOT / "scripts" / "bare_loop.py"


def process_kind(argv: list[str]) -> str | None:
    text = " ".join(argv)
    for marker, kind in (("run_system.py", "orchestrator"), ("uavtrack_sim.node", "sim"), ("bare_loop.py sim", "sim"),
                         ("uavtrack_uav", "uav"), ("bare_loop.py uavs", "uav"), ("uavtrack_base.node", "base"),
                         ("bare_loop.py base", "base")):
        if marker in text:
            return kind
    return None


class TreeSampler:
    """Samples CPU time and RSS of every descendant of this process every ``period`` s, in a thread."""

    def __init__(self, period: float = 0.05):
        self.period = period
        self.cpu: dict[int, float] = {}
        self.kinds: dict[int, str] = {}
        self.peak_rss = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def _run(self):
        me = os.getpid()
        while not self._stop.is_set():
            self.sample(me)
            self._stop.wait(self.period)

    def sample(self, root: int) -> None:
        total_rss = 0
        for pid, stat in descendants(root).items():
            if pid not in self.kinds:
                argv = command_line(pid)
                if argv is None:
                    continue
                kind = process_kind(argv)
                # None: not ours; a run_system not started by us: a child forked but not yet exec'd
                if kind is None or (kind == "orchestrator" and stat.ppid != root):
                    continue
                self.kinds[pid] = kind
            self.cpu[pid] = stat.cpu_s
            total_rss += stat.rss
        self.peak_rss = max(self.peak_rss, total_rss)

    def cpu_by_kind(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        for pid, kind in self.kinds.items():
            entry = out.setdefault(kind, {"processes": 0, "cpu_s": 0.0})
            entry["processes"] += 1
            entry["cpu_s"] += self.cpu.get(pid, 0.0)
        return out


def system_run(n: int, k: int, steps: int, out: Path, *extra: str) -> dict:
    """One run_system run; its figures."""
    started_unix = time.time()
    with TreeSampler() as sampler:
        proc = subprocess.run([sys.executable, str(RUN_SYSTEM), "--uavs", str(n), "--uav-processes", str(k),
                               "--steps", str(steps), "--out", str(out), "--quiet", "--startup-timeout", "600", *extra],
                              capture_output=True, text=True, timeout=1800)
    wall = time.time() - started_unix
    if proc.returncode != 0:
        raise SystemExit(f"run_system N={n} K={k} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    summary = json.loads((out / "summary.json").read_text())
    t = summary["timings"]
    first = t["started_unix_s"] + t["first_estimate_s"] - started_unix
    loop_s = t["last_estimate_s"] - t["first_estimate_s"]
    return {"command_to_first_estimate_s": first, "command_to_summary_s": wall,
            "loop_steps_per_s": steps / loop_s if loop_s > 0 else None,
            "cpu_s_per_step": {kind: {"total": v["cpu_s"] / steps, "per_process": v["cpu_s"] / steps / v["processes"],
                                      "processes": v["processes"]} for kind, v in sampler.cpu_by_kind().items()},
            "peak_rss_all_processes_mb": sampler.peak_rss / 2**20, "summary": summary}


def bare_run(n: int, k: int, steps: int) -> dict:
    """One bare lockstep loop in the same layout; its figures."""
    from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment
    from uavtrack_tools.ros.layout import uav_groups

    with claim_domain_id() as claim:
        env = isolated_environment(claim.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        common = ["--uavs", str(n), "--steps", str(steps)]
        py, script = sys.executable, str(BARE_LOOP)
        hung = []
        with TreeSampler() as sampler:
            procs = [subprocess.Popen([py, script, "sim", *common], env=env, stdout=subprocess.DEVNULL)]
            for group in uav_groups(n, k):
                ids = ",".join(str(i + 1) for i in group)
                procs.append(subprocess.Popen([py, script, "uavs", *common, "--ids", ids], env=env,
                                              stdout=subprocess.DEVNULL))
            base = subprocess.Popen([py, script, "base", *common], env=env, stdout=subprocess.PIPE, text=True)
            try:
                try:
                    output, _ = base.communicate(timeout=BARE_LOOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    raise SystemExit(f"bare loop N={n} K={k}: no end within {BARE_LOOP_TIMEOUT_S:g} s "
                                     f"(processes still alive: {[p.args[2] for p in procs if p.poll() is None]})") from None
                for p in procs:
                    try:
                        p.wait(timeout=60)
                    except subprocess.TimeoutExpired:
                        # the loop is done (the base has reported): a peer stuck in rclpy's destroy_node at
                        # exit (seen: the sim in destroy_service) is killed below, and the figures are kept
                        hung.append(p.args[2])
            finally:
                for p in [*procs, base]:
                    if p.poll() is None:
                        p.kill()
                        p.wait()
    if base.returncode != 0:
        raise SystemExit(f"bare loop N={n} K={k}: base exited {base.returncode}")
    loop_s = json.loads(output.strip().splitlines()[-1])["loop_s"]
    return {"loop_steps_per_s": steps / loop_s,
            "cpu_s_per_step": {kind: {"total": v["cpu_s"] / steps, "per_process": v["cpu_s"] / steps / v["processes"],
                                      "processes": v["processes"]} for kind, v in sampler.cpu_by_kind().items()},
            "peak_rss_all_processes_mb": sampler.peak_rss / 2**20, "hung_at_exit": hung}


def realtime_run(out: Path, quick: bool) -> dict:
    """One realtime run at N = 32, rate 10 (300 steps; 60 with ``--quick``): missing and late measurements,
    measurement-to-command latencies."""
    from uavtrack_tools.ros.layout import default_uav_processes

    n, k = 32, default_uav_processes(32)
    steps = 60 if quick else 300
    rt = system_run(n, k, steps, out, "--mode", "realtime", "--rate", "10", "--no-plots")
    s = rt["summary"]
    latency = command_latency_ms(out / "bag")
    return {"uavs": n, "uav_processes": k, "steps": steps,
            "missing_measurements": s.get("missing_measurements"), "late_measurements": s.get("late_measurements"),
            "late_fraction": (s.get("late_measurements") or 0) / (n * steps),
            "publication_latency_ms_p50": float(np.percentile(latency, 50)),
            "publication_latency_ms_p99": float(np.percentile(latency, 99)),
            "base_arrival_to_command_ms_p99": s.get("measurement_to_command_ms_p99"),
            "final_position_error": s.get("final_position_error"),
            "cpu_s_per_step": rt["cpu_s_per_step"]}


def median_figures(runs: list[dict]) -> dict:
    """Median of each numeric figure over the repetitions that have it (nested dicts alike; a process
    kind the sampler missed in one repetition is the median of the others); lists are joined."""
    out = {}
    keys = list(dict.fromkeys(key for r in runs for key in r))
    for key in keys:
        present = [r[key] for r in runs if r.get(key) is not None]
        if key == "summary" or not present:
            continue
        if isinstance(present[0], dict):
            out[key] = median_figures(present)
        elif isinstance(present[0], list):      # every repetition's entries (hung_at_exit)
            out[key] = [item for items in present for item in items]
        elif isinstance(present[0], (int, float)) and not isinstance(present[0], bool):
            out[key] = statistics.median(present)
            if len(present) < len(runs):
                out[f"{key}_repetitions"] = len(present)
        else:
            out[key] = present[0]
    return out


def publish_times(bag: Path, suffix: str) -> dict[str, dict[int, int]]:
    """topic -> step -> DDS source (publication) time in ns, for topics ending with ``suffix``."""
    from uavtrack_msgs_py.stamps import stamp_step
    from uavtrack_tools.bag import iter_messages, read_metadata

    names = [t["topic_metadata"]["name"] for t in read_metadata(bag)["topics_with_message_count"]]
    times: dict[str, dict[int, int]] = {}
    for m in iter_messages(bag, topics=[n for n in names if n.endswith(suffix)]):
        times.setdefault(m.topic, {})[stamp_step(m.message.header.stamp, 1.0)] = m.publish_time_ns
    return times


def command_latency_ms(bag: Path) -> np.ndarray:
    """Per step k: publication of the last command of step k+1 minus the last publication of a measurement of k."""
    meas, cmds = publish_times(bag, "/measurement"), publish_times(bag, "/cmd_heading")
    latencies = []
    for k in sorted(set.intersection(*(set(v) for v in meas.values()))):
        sent = [v.get(k + 1) for v in cmds.values()]
        if all(s is not None for s in sent):
            latencies.append((max(sent) - max(v[k] for v in meas.values())) / 1e6)
    return np.array(latencies)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    parser.add_argument("--repeat", type=int, default=3, help="interleaved rounds (medians reported)")
    parser.add_argument("--sizes", default="2,8,32,64", help="team sizes N")
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run of the script)")
    args = parser.parse_args()
    sizes = [int(v) for v in args.sizes.split(",")]
    from uavtrack_tools.ros.layout import default_uav_processes

    def steps_for(n, k):
        base = 300 if n <= 8 else 200
        return max(20, base // 10) if args.quick else base

    cases = []
    for n in sizes:
        # one process per UAV only for small teams: with 34 DDS participants discovery on this machine
        # completed in 10 s once and stalled (23 of 36 nodes visible after 5 minutes) another time
        layouts = {n, 1, default_uav_processes(n)} if n <= 8 else {default_uav_processes(n), 1}
        cases += [(n, k) for k in sorted(layouts, reverse=True)]
    rounds: dict[tuple[int, int], dict[str, list]] = {c: {"system": [], "bare": []} for c in cases}
    make_runs, realtime_runs = [], []
    results: dict = {"machine": {"cores": os.cpu_count(), "python": sys.version.split()[0]}, "repeat": args.repeat,
                     "cases": {}}
    with tempfile.TemporaryDirectory(prefix="uavtrack-bench-") as tmp:
        tmp = Path(tmp)
        for r in range(args.repeat):
            out = tmp / f"make_run_{r}"
            started = time.time()
            proc = subprocess.run([sys.executable, str(RUN_SYSTEM), "--out", str(out), "--quiet"],
                                  capture_output=True, text=True, timeout=600, cwd=ROOT)
            if proc.returncode != 0:
                raise SystemExit(f"make run equivalent failed:\n{proc.stdout}{proc.stderr}")
            make_runs.append(time.time() - started)
            for n, k in cases:
                steps = steps_for(n, k)
                print(f"round {r + 1}: N={n} K={k} ({steps} steps)", file=sys.stderr, flush=True)
                rounds[(n, k)]["system"].append(system_run(n, k, steps, tmp / f"sys_{n}_{k}_{r}", "--no-plots"))
                rounds[(n, k)]["bare"].append(bare_run(n, k, steps))
            if 32 in sizes:
                print(f"round {r + 1}: realtime N=32", file=sys.stderr, flush=True)
                realtime_runs.append(realtime_run(tmp / f"realtime_{r}", args.quick))
        raw = {f"N{n}_K{k}": {side: [{key: v for key, v in run.items() if key != "summary"} for run in runs]
                              for side, runs in sides.items()} for (n, k), sides in rounds.items()}
        results["raw_repetitions"] = raw
        for (n, k), runs in rounds.items():
            system, bare = median_figures(runs["system"]), median_figures(runs["bare"])
            ratios = [s["loop_steps_per_s"] / b["loop_steps_per_s"] for s, b in zip(runs["system"], runs["bare"])]
            results["cases"][f"N{n}_K{k}"] = {
                "uavs": n, "uav_processes": k, "layout": "one process per UAV" if k == n else f"{k} fleet process(es)",
                "default_layout": k == default_uav_processes(n),
                "steps": steps_for(n, k), "system": system, "bare_loop": bare,
                "system_over_bare_loop_rate": statistics.median(ratios),
                "equal_to_offline_checked_by_tests": True}
        results["make_run_n2_900_steps_command_to_summary_s"] = statistics.median(make_runs)
        if realtime_runs:
            fixed = {key: realtime_runs[0][key] for key in ("uavs", "uav_processes", "steps")}
            results["realtime_N32_rate10"] = {**median_figures(realtime_runs), **fixed, "repetitions": realtime_runs}
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
    results = stamped(results)
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        write_json_atomic(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
