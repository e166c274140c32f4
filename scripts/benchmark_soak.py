#!/usr/bin/env python3
"""Soak benchmark: every process's RSS over a long realtime run (is memory flat in the run's length?).

One ``run_system.py --mode realtime --rate R --steps S`` run (its bag recorded, no plots); every process of
its tree is sampled every ``--period`` s from /proc (RSS), and each sample's time is turned into the step
the run was at (realtime: step k is published ``k * dt / R`` after the first estimate, from summary.json's
timings). Reported per process: the RSS at ``--early`` steps, at the last step, and their ratio; and the
orchestrator's growth per step between the two (least squares over the samples in between).

  scripts/benchmark_soak.py --steps 20000 --rate 50 --json docs/performance/data/benchmark_soak.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from benchmark_system import RUN_SYSTEM, process_kind  # scripts/ is on sys.path (the script's own directory)
from uavtrack_tools.ros.procfs import command_line, descendants


def _tree(root: int) -> dict[int, int]:
    """pid -> RSS (bytes) of every descendant of ``root``."""
    return {pid: stat.rss for pid, stat in descendants(root).items()}


def _name(pid: int) -> str | None:
    """The process's role: orchestrator, sim, base, or the UAV process's own name (uavK, fleetK)."""
    argv = command_line(pid)
    if argv is None:
        return None
    kind = process_kind(argv)
    if kind == "uav":
        text = " ".join(argv)
        for marker in ("__node:=fleet", "__ns:=/uav"):
            if marker in text:
                return marker.split("=")[-1].lstrip("/") + text.split(marker, 1)[1].split()[0]
    return kind


class RssSampler:
    """Samples the RSS of every named process of this process's tree every ``period`` s, in a thread."""

    def __init__(self, period: float):
        self.period, self.samples = period, []       # (unix time, {name: rss bytes})
        self.names: dict[int, str | None] = {}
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
            now, sample = time.time(), {}
            for pid, rss in _tree(me).items():
                name = self.names.get(pid) or _name(pid)   # None is asked again: forked, not yet exec'd
                if name is not None:
                    self.names[pid] = name
                    sample[name] = sample.get(name, 0) + rss
            self.samples.append((now, sample))
            self._stop.wait(self.period)


def figures(samples, first_estimate_unix: float, step_s: float, steps: int, early: int) -> dict:
    """Per process: RSS (MB) at ``early`` steps and at the end, their ratio; the orchestrator's slope."""
    at = [((t - first_estimate_unix) / step_s, sample) for t, sample in samples]
    during = [(k, s) for k, s in at if 0 <= k <= steps]
    if not during:
        raise SystemExit("no RSS sample fell inside the run")
    first = min(during, key=lambda ks: abs(ks[0] - early))
    last = during[-1]
    out = {}
    for name in sorted(last[1]):
        start, end = first[1].get(name), last[1][name]
        out[name] = {"rss_early_mb": None if start is None else round(start / 2**20, 2),
                     "rss_end_mb": round(end / 2**20, 2),
                     "end_over_early": None if not start else round(end / start, 4)}
    series = [(k, s["orchestrator"]) for k, s in during if k >= first[0] and "orchestrator" in s]
    if len(series) > 2:
        k, rss = np.array(series, dtype=float).T
        out["orchestrator"]["growth_bytes_per_step"] = round(float(np.polyfit(k, rss, 1)[0]), 1)
    return {"early_step": round(first[0]), "last_sampled_step": round(last[0]), "processes": out}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--rate", type=float, default=50.0, help="realtime speed-up (dt = 1 s: steps per second)")
    parser.add_argument("--uavs", type=int, default=2)
    parser.add_argument("--early", type=int, default=1000, help="the step whose RSS the end is compared with")
    parser.add_argument("--period", type=float, default=1.0, help="seconds between RSS samples")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="benchmark_soak_") as tmp, RssSampler(args.period) as sampler:
        out = Path(tmp) / "run"
        run = subprocess.run([sys.executable, str(RUN_SYSTEM), "--mode", "realtime", "--rate", str(args.rate),
                              "--steps", str(args.steps), "--uavs", str(args.uavs), "--no-plots", "--quiet",
                              "--out", str(out)], capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"run_system failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
        summary = json.loads((out / "summary.json").read_text())
    timings = summary["timings"]
    step_s = summary["dt"] / args.rate
    report = {"uavs": args.uavs, "steps": args.steps, "rate": args.rate, "sample_period_s": args.period,
              "steps_completed": summary["steps_completed"], "missing_measurements": summary["missing_measurements"],
              **figures(sampler.samples, timings["started_unix_s"] + timings["first_estimate_s"], step_s,
                        args.steps, args.early),
              "series": [[round(t - timings["started_unix_s"], 2), {n: round(v / 2**20, 2) for n, v in s.items()}]
                         for t, s in sampler.samples]}
    for name, entry in report["processes"].items():
        print(f"{name}: {entry['rss_early_mb']} MB at step {report['early_step']}, {entry['rss_end_mb']} MB at step "
              f"{report['last_sampled_step']} ({entry['end_over_early']} x)"
              + (f", {entry['growth_bytes_per_step']} B/step" if "growth_bytes_per_step" in entry else ""))
    if args.json:
        from benchmark_stamp import stamped
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(stamped(report), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
