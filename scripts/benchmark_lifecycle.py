#!/usr/bin/env python3
"""The managed graph's start-up and a killed base's recovery (figures, not assertions).

    benchmark_lifecycle.py [--repeat 5] [--steps 60] [--compare-tree DIR] [--json OUT]

Each round, in this order: ``run_system.py --steps S`` of this tree (lockstep, N = 2, no plots) and, with
``--compare-tree``, of another checkout (its own ``.venv``), alternating which goes first; then a run
with ``--respawn --kill base_station@S/2``. Reported, medians over the rounds: command to first estimate
(summary.json ``timings.first_estimate_s``), the lifecycle's configure and activate (``timings``, and the
slowest node's transition from ``lifecycle``), the end-of-run shutdown, and the killed base's recovery:
seconds from its death to the next estimate (``base_outages.recovered_s``, every round's as well as the
median) and the run's wall time against the fault-free one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]



def run(tree: Path, out: Path, *args: str) -> dict:
    """One run_system of ``tree`` (with that tree's own virtualenv); its summary.json."""
    python = tree / ".venv" / "bin" / "python"
    started = time.monotonic()
    proc = subprocess.run([str(python), str(tree / "scripts" / "run_system.py"), "--out", str(out), "--quiet",
                           "--no-plots", *args], capture_output=True, text=True, timeout=600, cwd=tree)
    if proc.returncode != 0:
        raise SystemExit(f"run_system of {tree} failed:\n{proc.stdout}{proc.stderr}")
    summary = json.loads((out / "summary.json").read_text())
    summary["command_s"] = time.monotonic() - started
    return summary


def startup_figures(s: dict) -> dict:
    t = s["timings"]
    figures = {"first_estimate_s": t["first_estimate_s"], "command_s": s["command_s"], "wall_s": s["wall_s"]}
    for key in ("configured_s", "activated_s"):
        if key in t:
            figures[key] = t[key]
    if "nodes_shut_down_s" in t and "last_estimate_s" in t:
        figures["shutdown_s"] = t["nodes_shut_down_s"] - t["last_estimate_s"]
    for transition, times in s.get("lifecycle", {}).items():
        figures[f"{transition}_slowest_node_s"] = times["max_s"]
    return figures


def medians(rows: list[dict]) -> dict:
    keys = sorted(set.intersection(*(set(r) for r in rows))) if rows else []
    return {k: statistics.median(r[k] for r in rows) for k in keys}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="rounds (medians reported)")
    parser.add_argument("--steps", type=int, default=60, help="steps of each run")
    parser.add_argument("--compare-tree", type=Path, default=None, metavar="DIR",
                        help="another checkout (with its .venv) whose start-up to measure alternately")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    args = parser.parse_args()
    trees = {"this": ROOT, **({"compared": args.compare_tree.resolve()} if args.compare_tree else {})}
    startups: dict[str, list[dict]] = {name: [] for name in trees}
    recoveries = []
    with tempfile.TemporaryDirectory(prefix="uavtrack-lifecycle-") as tmp:
        for r in range(args.repeat):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in order:
                print(f"round {r + 1}: start-up, {name} tree", file=sys.stderr, flush=True)
                s = run(trees[name], Path(tmp) / f"{name}_{r}", "--steps", str(args.steps))
                startups[name].append(startup_figures(s))
            print(f"round {r + 1}: killed base", file=sys.stderr, flush=True)
            s = run(ROOT, Path(tmp) / f"kill_{r}", "--steps", str(args.steps), "--respawn", "--kill",
                    f"base_station@{args.steps // 2}")
            (outage,) = s["base_outages"]
            recoveries.append({"recovered_s": outage["recovered_s"], "wall_s": s["wall_s"],
                               "nees_after_outage": outage["nees_after_outage"]})
            print(f"round {r + 1}: the base recovered in {outage['recovered_s']:.3f} s", file=sys.stderr, flush=True)
    commits = {name: subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                                    text=True).stdout.strip() for name, tree in trees.items()}
    results = {"repeat": args.repeat, "steps": args.steps, "trees": {k: str(v) for k, v in trees.items()},
               "tree_commits": commits,
               "startup": {name: {**medians(rows), "repetitions": rows} for name, rows in startups.items()},
               "killed_base": {**medians(recoveries), "repetitions": recoveries}}
    if "compared" in trees:
        results["first_estimate_ratio"] = (results["startup"]["this"]["first_estimate_s"]
                                           / results["startup"]["compared"]["first_estimate_s"])
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
