#!/usr/bin/env python3
"""Many targets: the tracker against the issue's cases, and the team controller against its baselines.

    benchmark_multitarget.py [--seeds 20] [--steps 600] [--cases all] [--associations gnn,jpda]
                             [--controllers osa,nearest,none] [--workers W] [--graph-steps 300]
                             [--json OUT] [--plots DIR]

Every run is ``multitarget.simulation.simulate_multi`` (M = 3 targets, N = 4 UAVs in the default formation,
detection probability 0.9 unless a case says otherwise) and its ``summary``. Cases:

* ``separated``: the default spread (targets 2.4 km apart), 2 false echoes per UAV per step over the whole
  delay/Doppler window (0-180 km, +-210 m/s), tracks from priors;
* ``dense``: 500 false echoes per UAV per step, detection probability 0.8;
* ``born_separated`` / ``born_dense``: the same, no prior (``tracker.initiation: echoes``);
* ``encounter``: two of the targets pass within about 50 m at 10 m/s relative speed (opposite courses,
  low process noise so that the geometry holds), the third far off; sparse clutter.

Per case and association: per seed the worst target's tracked fraction, swaps, false tracks, GOSPA and its
ratio to the known-association bank's, and the base's association+update time per step; aggregated: runs
with a lost target (worst fraction < 0.99), runs with a swap, mean false tracks, the GOSPA ratio of the means,
the median update time. The controller study (case ``separated``, GNN): the same figures per controller, on
the same seeds (``--plots``: GOSPA against time per controller, and per case). The graph: one lockstep
``run_system`` of the ``separated`` case (``--graph-steps``, 0 to skip), the base's plan + update median per
step from its summary.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from uavtrack_core.multitarget import ospa
from uavtrack_core.multitarget.simulation import simulate_multi, summary
from uavtrack_core.scenario import load_scenario, with_formation, with_targets

ROOT = Path(__file__).resolve().parents[1]

SPARSE = {"measurement.detection_probability": 0.9, "measurement.clutter_rate": 2.0}
DENSE = {"measurement.detection_probability": 0.8, "measurement.clutter_rate": 500.0}
ECHOES = {"tracker.initiation": "echoes"}
ENCOUNTER = {
    # targets 0 and 1 on opposite courses 50 m apart, closing at 10 m/s, abreast at step 100
    "target.initial_state": [2000.0, -500.0, 0.0, 5.0, 2050.0, 500.0, 0.0, -5.0, -1500.0, 1500.0, 10.0, 0.0],
    "target.process_noise_diag": [0.1, 0.1, 0.001, 0.001],
}
CASES = {
    "separated": SPARSE,
    "dense": DENSE,
    "born_separated": {**SPARSE, **ECHOES},
    "born_dense": {**DENSE, **ECHOES},
    "encounter": {**SPARSE, **ENCOUNTER},
}


def scenario_of(case: str, association: str, controller: str, steps: int):
    base = with_targets(with_formation(load_scenario(), 4), 3)
    return base.with_parameters(**{**CASES[case], "tracker.association": association, "controller": controller,
                                   "steps": steps})


def one(task):
    case, association, controller, seed, steps = task
    sc = scenario_of(case, association, controller, steps)
    started = time.process_time()
    run = simulate_multi(sc, seed=seed)
    figures = summary(run, sc)
    figures.update(case=case, association=association, cpu_s=time.process_time() - started,
                   confirmed_within=_confirmation_delays(run))
    figures["gospa"] = ospa.gospa_series([x[:, :2] for x in run.truth_states[1:]],
                                         [run.confirmed_xy(k) for k in range(1, run.steps + 1)],
                                         sc.targets.ospa_cutoff, sc.targets.ospa_order).tolist()
    return figures


def _confirmation_delays(run) -> float:
    """The slowest target's steps from its first step to the first step it was matched by a confirmed track
    (within the cut-off), NaN if some target never was."""
    first = {}
    for k in range(1, run.steps + 1):
        truth = run.truth_states[k][:, :2]
        parts = ospa.gospa(truth, run.confirmed_xy(k), 100.0, 2.0)
        for i, _ in parts.assignment.tolist():
            first.setdefault(int(run.truth_ids[k][i]), k)
    ids = {int(j) for ids in run.truth_ids for j in ids.tolist()}
    return float(max(first.get(j, np.nan) for j in ids)) if len(first) == len(ids) else float("nan")


def aggregate(rows: list[dict]) -> dict:
    worst = [r["targets_tracked_fraction"] for r in rows]
    gospa = float(np.mean([r["gospa_mean"] for r in rows]))
    bank = float(np.mean([r["gospa_known_association_mean"] for r in rows]))
    delays = [r["confirmed_within"] for r in rows]
    return {
        "runs": len(rows),
        "worst_tracked_fraction_min": float(min(worst)),
        "worst_tracked_fraction_median": float(statistics.median(worst)),
        "runs_with_lost_target": int(sum(w < 0.99 for w in worst)),
        "runs_with_swap": int(sum(r["track_swaps"] > 0 for r in rows)),
        "runs_disturbed": int(sum(w < 0.99 or r["track_swaps"] > 0 for w, r in zip(worst, rows))),
        "false_tracks_per_run": float(np.mean([r["false_tracks"] for r in rows])),
        "gospa_mean": gospa, "gospa_known_association_mean": bank,
        "gospa_over_known_association": gospa / bank,
        "update_ms_median": float(statistics.median(r["update_ms_median"] for r in rows)),
        "step_ms_median": float(statistics.median(r["step_ms_median"] for r in rows)),
        "confirmed_within_steps_max": float(np.max(delays)) if np.all(np.isfinite(delays)) else None,
        "cpu_s": float(sum(r["cpu_s"] for r in rows)),
    }


def graph_run(steps: int) -> dict:
    """One lockstep run_system of the separated case (seed 0): its summary's multi-target figures."""
    overrides = ["--targets", "3", "--uavs", "4", "--detection-probability", "0.9", "--clutter-rate", "2"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_system.py"), *overrides, "--steps",
                               str(steps), "--out", str(out), "--quiet", "--no-plots", "--no-record"],
                              capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            raise SystemExit(f"run_system failed:\n{proc.stdout}{proc.stderr}")
        s = json.loads((out / "summary.json").read_text())
    keys = ("steps_completed", "step_ms_median", "gospa_mean", "gospa_over_known_association",
            "targets_tracked_fraction", "track_swaps", "false_tracks", "wall_s")
    return {"command": "run_system.py " + " ".join(overrides) + f" --steps {steps}", **{k: s.get(k) for k in keys}}


def plot(rows, cases, associations, controllers, out_dir: Path) -> None:
    from uavtrack_core.plots import plot_gospa

    def series(pick):
        return np.array([r["gospa"] for r in rows if pick(r)])
    if controllers:
        plot_gospa({c: series(lambda r, c=c: r["case"] == "separated" and r["association"] == "gnn"
                              and r["controller"] == c) for c in controllers},
                   out_dir / "gospa_controllers.png", title="GOSPA per controller (separated targets, GNN)")
    for c in cases:
        plot_gospa({a: series(lambda r, a=a, c=c: r["case"] == c and r["association"] == a and r["controller"] == "osa")
                    for a in associations}, out_dir / f"gospa_{c}.png", title=f"GOSPA, case {c} (osa)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--cases", default="all", help=f"comma-separated, of {', '.join(CASES)}")
    p.add_argument("--associations", default="gnn,jpda")
    p.add_argument("--controllers", default="osa,nearest,none", help="the controller study (case separated, gnn)")
    p.add_argument("--workers", type=int, default=os.cpu_count())
    p.add_argument("--graph-steps", type=int, default=300, help="steps of the ROS graph's run (0: none)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--plots", type=Path, default=None, help="write GOSPA-against-time plots here")
    args = p.parse_args(argv)
    cases = list(CASES) if args.cases == "all" else args.cases.split(",")
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        p.error(f"unknown case {unknown[0]!r} (known: {', '.join(CASES)})")
    associations = args.associations.split(",")
    controllers = [c for c in args.controllers.split(",") if c]
    tasks = [(c, a, "osa", s, args.steps) for c in cases for a in associations for s in range(args.seeds)]
    tasks += [("separated", "gnn", c, s, args.steps) for c in controllers if c != "osa" for s in range(args.seeds)]
    started = time.monotonic()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(one, tasks, chunksize=1))
    wall = time.monotonic() - started
    results = {"seeds": args.seeds, "steps": args.steps, "targets": 3, "uavs": 4, "wall_s": wall, "cases": {},
               "controllers": {}}
    for c in cases:
        for a in associations:
            mine = [r for r in rows if r["case"] == c and r["association"] == a and r["controller"] == "osa"]
            results["cases"][f"{c}/{a}"] = aggregate(mine)
    if "separated" in cases and "gnn" in associations:
        for ctl in controllers:
            mine = [r for r in rows if r["case"] == "separated" and r["association"] == "gnn" and r["controller"] == ctl]
            results["controllers"][ctl] = aggregate(mine)
    if args.graph_steps > 0:
        results["graph"] = graph_run(args.graph_steps)
    if args.plots:
        plot(rows, cases, associations, controllers, args.plots)
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
