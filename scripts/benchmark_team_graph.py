#!/usr/bin/env python3
"""The decentralized team's ROS graph against the centralized one: loop rate and CPU per process.

    benchmark_team_graph.py [--sizes 8,32] [--steps 200] [--repeat 1] [--json OUT]

Per team size N, interleaved per repeat: ``run_system`` lockstep, controller osa, with its bag, as

* ``centralized``: the base station and the default UAV layout (``run_system --help``);
* ``centralized-per-uav``: the base station and one process per UAV (the team's layout);
* ``decentralized``: full links, a member process per UAV, no base.

Each run's loop rate (steps per second between the first and the last estimate) and the CPU seconds per
step of each process kind (orchestrator, sim, uav, base: in all and per process) over the same interval,
sampled from /proc every 50 ms (start-up and shut-down left out); the medians over the repeats.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("benchmark_system", ROOT / "scripts" / "benchmark_system.py")
benchmark_system = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(benchmark_system)

#: layout -> (UAV processes given N, run_system's extra arguments)
LAYOUTS = {
    "centralized": (None, ()),
    "centralized-per-uav": (lambda n: n, ()),
    "decentralized": (lambda n: n, ("--architecture", "decentralized")),
}


class LoopSampler(benchmark_system.TreeSampler):
    """``TreeSampler`` that keeps every sample's time and CPU per process, so that the CPU of the loop alone
    (first to last estimate, without the processes' start-up and shut-down) can be read afterwards."""

    def __init__(self, period: float = 0.05):
        super().__init__(period)
        self.history: list[tuple[float, dict[int, float]]] = []

    def sample(self, root: int) -> None:
        super().sample(root)
        self.history.append((time.time(), dict(self.cpu)))

    def cpu_between(self, start: float, end: float) -> dict[str, dict]:
        """Per process kind: processes and CPU seconds between the samples nearest ``start`` and ``end``."""
        first = min(self.history, key=lambda h: abs(h[0] - start))[1]
        last = min(self.history, key=lambda h: abs(h[0] - end))[1]
        out: dict[str, dict] = {}
        for pid, kind in self.kinds.items():
            if pid in last:
                entry = out.setdefault(kind, {"processes": 0, "cpu_s": 0.0})
                entry["processes"] += 1
                entry["cpu_s"] += last[pid] - first.get(pid, 0.0)
        return out


def one_run(n: int, layout: str, steps: int, out: Path) -> dict:
    """One run_system run of ``layout``: its loop rate and each kind's CPU per step over the loop."""
    import json
    import subprocess

    from uavtrack_tools.ros.layout import default_uav_processes

    processes, extra = LAYOUTS[layout]
    k = default_uav_processes(n) if processes is None else processes(n)
    with LoopSampler() as sampler:
        proc = subprocess.run([sys.executable, str(benchmark_system.RUN_SYSTEM), "--uavs", str(n), "--uav-processes",
                               str(k), "--steps", str(steps), "--out", str(out), "--quiet", "--no-plots",
                               "--startup-timeout", "600", *extra], capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise SystemExit(f"run_system N={n} {layout} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    summary = json.loads((out / "summary.json").read_text())
    t = summary["timings"]
    first, last = t["started_unix_s"] + t["first_estimate_s"], t["started_unix_s"] + t["last_estimate_s"]
    loop_s = last - first
    cpu = sampler.cpu_between(first, last)
    return {"uav_processes": k, "loop_steps_per_s": steps / loop_s if loop_s > 0 else None,
            "cpu_s_per_step": {kind: {"total": v["cpu_s"] / steps, "per_process": v["cpu_s"] / steps / v["processes"],
                                      "processes": v["processes"]} for kind, v in cpu.items()},
            "command_to_summary_s": t.get("bag_closed_s"), "position_rmse": summary.get("position_rmse"),
            "peer_bytes_per_step": summary.get("peer_bytes_per_step")}


def medians(runs: list[dict]) -> dict:
    """The median loop rate and CPU per step per process kind over ``runs``."""
    import numpy as np

    rates = [r["loop_steps_per_s"] for r in runs if r["loop_steps_per_s"]]
    kinds = sorted({kind for r in runs for kind in r["cpu_s_per_step"]})
    return {
        "runs": len(runs),
        "uav_processes": runs[0]["uav_processes"],
        "loop_steps_per_s": float(np.median(rates)) if rates else None,
        "cpu_ms_per_step": {kind: {"total": 1e3 * float(np.median([r["cpu_s_per_step"][kind]["total"] for r in runs])),
                                   "per_process": 1e3 * float(np.median([r["cpu_s_per_step"][kind]["per_process"]
                                                                         for r in runs])),
                                   "processes": runs[0]["cpu_s_per_step"][kind]["processes"]}
                            for kind in kinds if all(kind in r["cpu_s_per_step"] for r in runs)},
        "position_rmse": runs[0]["position_rmse"],
        "peer_bytes_per_step": runs[0]["peer_bytes_per_step"],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="8,32", help="comma-separated team sizes")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--per-uav-max", type=int, default=8,
                   help="run centralized-per-uav only up to this N (its start-up with a process per UAV is long)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    sizes = [int(n) for n in args.sizes.split(",")]
    runs: dict[tuple[int, str], list[dict]] = {}
    started, load_before = time.monotonic(), os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="uavtrack_team_graph_") as tmp:
        for r in range(args.repeat):
            for n in sizes:
                for layout in [name for name in LAYOUTS if name != "centralized-per-uav" or n <= args.per_uav_max]:
                    out = Path(tmp) / f"{layout}_{n}_{r}"
                    figures = one_run(n, layout, args.steps, out)
                    runs.setdefault((n, layout), []).append(figures)
                    print(f"N = {n} {layout}: {figures['loop_steps_per_s']:.1f} steps/s", file=sys.stderr)
    results = {"steps": args.steps, "repeat": args.repeat, "controller": "osa", "cpu_count": os.cpu_count(),
               "wall_s": time.monotonic() - started, "load_average_before": list(load_before),
               "load_average_after": list(os.getloadavg()),
               "sizes": {str(n): {layout: medians(runs[(n, layout)]) for layout in LAYOUTS if (n, layout) in runs}
                         for n in sizes}}
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
