#!/usr/bin/env python3
"""The study engine on a Dask LocalCluster against the multiprocessing path it replaced, interleaved.

    benchmark_study.py --seeds S --steps T --json OUT [--rounds R] [--workers W] [--controllers ...] [--quiet]

Each round flies the same Monte-Carlo runs (the controllers on seeds 0..S-1 of the paper scenario) twice:

* ``multiprocessing``: the path ``scripts/benchmark_tracking.py`` had before the study engine, kept here only
  as the baseline: a ``ProcessPoolExecutor`` of W processes over tasks of a controller group x a chunk of
  seeds (``montecarlo.simulate_together``; the chunk splits each group's seeds into as few tasks as give
  every worker one), each task's RunMetrics returned in memory;
* ``study``: ``uavtrack_tools.study.engine.run_study`` of the same runs on a LocalCluster of W workers into a
  temporary study directory: the cluster's start, the Parquet part per task, ``summary.json`` and the
  cluster's shutdown all inside the timed call.

The order alternates from round to round (the machine may be shared). Per path: each round's wall time,
the median, controller-steps per second (controllers x seeds x steps / median wall) and the tasks' CPU
seconds; ``study_over_multiprocessing`` is the ratio of the median walls (the goal: at most 1.10), and
``results_equal`` whether every seed's RMSE, NEES and PCRLB arrays were the same on both paths.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from uavtrack_core.controller_registry import PAPER_CONTROLLERS
from uavtrack_core.files import write_json_atomic
from uavtrack_core.montecarlo import simulate_together
from uavtrack_core.scenario import load_scenario
from uavtrack_tools.study import store
from uavtrack_tools.study.engine import run_study
from uavtrack_tools.study.fly import hold_freed_memory
from uavtrack_tools.study.spec import spec_from_document
from uavtrack_tools.study.summary import cell_runs
from uavtrack_tools.study.tasks import COST_ORDER, task_groups

_SCENARIO = None


def _init() -> None:
    global _SCENARIO
    hold_freed_memory()
    _SCENARIO = load_scenario()


def _baseline_task(args):
    """A group of controllers over a chunk of seeds: [(controller, RunMetrics)] and the task's CPU seconds."""
    group, seeds, steps = args
    started = time.process_time()
    out = [(c, m) for c, runs in zip(group, simulate_together(_SCENARIO, group, seeds, steps=steps))
           for m in runs.run_metrics(_SCENARIO)]
    return out, time.process_time() - started


def multiprocessing_path(controllers, seeds: int, steps: int, workers: int) -> dict:
    """The former path: its wall and CPU seconds, the chunk, and every controller's RunMetrics in seed order."""
    started = time.perf_counter()
    groups = task_groups(controllers)
    chunk = math.ceil(seeds / math.ceil(workers / len(groups)))
    tasks = [(tuple(g), list(range(first, min(seeds, first + chunk))), steps)
             for g in groups for first in range(0, seeds, chunk)]
    tasks.sort(key=lambda t: (min(COST_ORDER.get(c, -1) for c in t[0]), -len(t[0]), t[1][0]))
    results = {c: [] for c in controllers}
    cpu = 0.0
    with ProcessPoolExecutor(max_workers=workers, initializer=_init) as pool:
        for future in as_completed([pool.submit(_baseline_task, t) for t in tasks]):
            out, seconds = future.result()
            cpu += seconds
            for controller, m in out:
                results[controller].append(m)
    wall = time.perf_counter() - started
    return {"wall_s": wall, "cpu_s": cpu, "chunk": chunk,
            "runs": {c: sorted(r, key=lambda m: m.seed) for c, r in results.items()}}


def study_path(controllers, seeds: int, steps: int, workers: int, quiet: bool) -> dict:
    """The study engine on a LocalCluster: the timed call's wall, the tasks' CPU seconds, the chunk and the runs."""
    spec = spec_from_document({"controllers": list(controllers), "seeds": seeds, "steps": steps})
    with tempfile.TemporaryDirectory(prefix="benchmark_study-") as scratch:
        directory = Path(scratch) / "study"
        started = time.perf_counter()
        summary = run_study(spec, directory, workers=workers, progress=not quiet)
        wall = time.perf_counter() - started
        table = store.read_results(directory, 0)
        runs = {c: cell_runs(table, c) for c in controllers}
        chunk = store.read_study(directory)["chunk"]
    return {"wall_s": wall, "cpu_s": summary["cpu_s"], "chunk": chunk, "session_wall_s": summary["wall_s"],
            "runs": runs}


def same_runs(a: dict, b: dict) -> bool:
    """Every controller's seeds, squared errors, NEES and PCRLB equal on both paths."""
    return all(len(a[c]) == len(b[c]) and all(
        x.seed == y.seed and np.array_equal(x.squared_error, y.squared_error) and np.array_equal(x.nees, y.nees)
        and np.array_equal(x.pcrlb, y.pcrlb) for x, y in zip(a[c], b[c])) for c in a)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--controllers", nargs="+", default=list(PAPER_CONTROLLERS))
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--quiet", action="store_true", help="no progress bar of the study path")
    args = parser.parse_args(argv)
    if min(args.seeds, args.steps, args.rounds, args.workers) < 1:
        parser.error("--seeds, --steps, --rounds and --workers must be positive")
    controllers = tuple(args.controllers)
    paths = {"multiprocessing": lambda: multiprocessing_path(controllers, args.seeds, args.steps, args.workers),
             "study": lambda: study_path(controllers, args.seeds, args.steps, args.workers, args.quiet)}
    rounds = {name: [] for name in paths}
    equal = True
    for r in range(args.rounds):
        order = list(paths) if r % 2 == 0 else list(reversed(paths))
        done = {}
        for name in order:
            done[name] = paths[name]()
            print(f"round {r + 1}/{args.rounds} {name}: {done[name]['wall_s']:.1f} s", flush=True)
        equal = equal and same_runs(done["multiprocessing"]["runs"], done["study"]["runs"])
        for name in paths:
            rounds[name].append({k: v for k, v in done[name].items() if k != "runs"})
    steps_total = len(controllers) * args.seeds * args.steps
    document = {"seeds": args.seeds, "steps": args.steps, "controllers": list(controllers), "workers": args.workers,
                "rounds": args.rounds, "cpu_count": os.cpu_count(), "controller_steps": steps_total, "paths": {}}
    for name, entries in rounds.items():
        median = statistics.median(e["wall_s"] for e in entries)
        document["paths"][name] = {"wall_s": [round(e["wall_s"], 3) for e in entries], "wall_s_median": round(median, 3),
                                   "controller_steps_per_s": steps_total / median,
                                   "cpu_s": [round(e["cpu_s"], 3) for e in entries], "chunk": entries[0]["chunk"]}
    ratio = document["paths"]["study"]["wall_s_median"] / document["paths"]["multiprocessing"]["wall_s_median"]
    document["study_over_multiprocessing"] = ratio
    document["results_equal"] = equal
    document["goal_study_at_most_10_percent_slower"] = ratio <= 1.10
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)

    write_json_atomic(args.json, stamped(document))
    for name, p in document["paths"].items():
        print(f"{name:<16} median {p['wall_s_median']:.1f} s, {p['controller_steps_per_s']:.0f} controller-steps/s, "
              f"chunk {p['chunk']}")
    print(f"study / multiprocessing = {ratio:.3f}; results equal: {equal}; wrote {args.json}")
    return 0 if equal else 1


if __name__ == "__main__":
    sys.exit(main())
