#!/usr/bin/env python3
"""The managed graph's start-up and a killed base's and sim's recovery (figures, not assertions).

    benchmark_lifecycle.py [--repeat 5] [--steps 60] [--compare-tree DIR] [--no-startup] [--json OUT]

Each round, in this order: ``run_system.py --steps S`` of this tree (lockstep, N = 2, no plots) and, with
``--compare-tree``, of another checkout (its own ``.venv``), alternating which goes first (``--no-startup``:
none); then a run with ``--respawn --kill base_station@S/2`` and one with ``--respawn --kill sim@S/2``.
Reported, medians over the rounds: command to first estimate (summary.json ``timings.first_estimate_s``), the
lifecycle's configure and activate (``timings``, and the slowest node's transition from ``lifecycle``), the
end-of-run shutdown; and for each killed node, every round: seconds from its death to the next estimate
(from the killed process's last log line, its ``fault injection: SIGKILL`` one, to when the orchestrator had
the estimate: ``recovered_unix_s``), the orchestrator's own figure (``recovered_s``, from when it saw the
death), where the time went (death seen, the new node created, configured, active, and for the base the
checkpoint restored once the graph had matched, each from the new process's log) and whether the new
process was a warm spare.
"""

from __future__ import annotations

import argparse
import json
import re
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
    return {k: statistics.median(r[k] for r in rows) for k in keys
            if all(isinstance(r[k], (int, float)) and not isinstance(r[k], bool) for r in rows)}


#: the killed node's log lines that mark its recovery, each the first after the one before
#: (phase, base's line, sim's line); None: no such line for that node
PHASES = (("created_s", "bringing itself up (autostart)", "bringing itself up (autostart)"),
          ("configured_s", "base station configured", "sim configured"),
          ("active_s", "base station active", "sim resumed after step"),
          ("restored_s", "resumed after step", None))
LOG_LINE = re.compile(r"^\[[A-Z]+\] \[([0-9.]+)\] \[[^]]+\]: (.*)$")


def log_times(path: Path) -> list[tuple[float, str]]:
    """(Unix time, message) of each ROS log line of ``path``."""
    lines = []
    for line in path.read_text(errors="replace").splitlines():
        if m := LOG_LINE.match(line):
            lines.append((float(m.group(1)), m.group(2)))
    return lines


def recovery(run_dir: Path, node: str, outage: dict) -> dict:
    """One killed node's recovery: seconds from its death (its log's ``fault injection: SIGKILL`` line) to
    each phase of the new process, to the death seen and to the next estimate (the orchestrator's times)."""
    lines = log_times(run_dir / "logs" / f"{node}.log")
    died = next(t for t, text in lines if "fault injection: SIGKILL" in text)
    figures = {"death_to_estimate_s": outage["recovered_unix_s"] - died, "recovered_s": outage["recovered_s"],
               "death_seen_s": outage["seen_unix_s"] - died, "warm_spare": bool(outage.get("warm_spare"))}
    after = died
    for phase, base_line, sim_line in PHASES:
        marker = base_line if node == "base_station" else sim_line
        if marker is None:
            continue
        after = next((t for t, text in lines if t >= after and marker in text), None)
        if after is None:
            break
        figures[phase] = after - died
    return figures


def killed(rounds: list[dict]) -> dict:
    """Medians, the slowest round and how many rounds recovered within 2 s, then every round."""
    times = [r["death_to_estimate_s"] for r in rounds]
    return {**medians(rounds), "max_death_to_estimate_s": max(times, default=None),
            "within_2_s": sum(t <= 2.0 for t in times), "warm_spares": sum(r["warm_spare"] for r in rounds),
            "repetitions": rounds}


def kill_round(tmp: Path, r: int, node: str, steps: int) -> dict:
    """One run with ``node`` SIGKILLed at the middle step (``--respawn``): its recovery figures."""
    out = tmp / f"kill_{node}_{r}"
    s = run(ROOT, out, "--steps", str(steps), "--respawn", "--kill", f"{node}@{steps // 2}")
    (outage,) = s["base_outages" if node == "base_station" else "sim_outages"]
    figures = {**recovery(out, node, outage), "wall_s": s["wall_s"]}
    if outage.get("nees_after_outage") is not None:
        figures["nees_after_outage"] = outage["nees_after_outage"]
    print(f"round {r + 1}: {node} killed: the next estimate {figures['death_to_estimate_s']:.3f} s after its death "
          f"({'warm spare' if figures['warm_spare'] else 'started afresh'})", file=sys.stderr, flush=True)
    return figures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="rounds (medians reported)")
    parser.add_argument("--steps", type=int, default=60, help="steps of each run")
    parser.add_argument("--compare-tree", type=Path, default=None, metavar="DIR",
                        help="another checkout (with its .venv) whose start-up to measure alternately")
    parser.add_argument("--no-startup", action="store_true", help="only the killed-node runs")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    args = parser.parse_args()
    trees = {"this": ROOT, **({"compared": args.compare_tree.resolve()} if args.compare_tree else {})}
    startups: dict[str, list[dict]] = {name: [] for name in trees}
    recoveries: dict[str, list[dict]] = {"base_station": [], "sim": []}
    with tempfile.TemporaryDirectory(prefix="uavtrack-lifecycle-") as tmp:
        for r in range(args.repeat):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in [] if args.no_startup else order:
                print(f"round {r + 1}: start-up, {name} tree", file=sys.stderr, flush=True)
                s = run(trees[name], Path(tmp) / f"{name}_{r}", "--steps", str(args.steps))
                startups[name].append(startup_figures(s))
            for node in recoveries:
                recoveries[node].append(kill_round(Path(tmp), r, node, args.steps))
    commits = {name: subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                                    text=True).stdout.strip() for name, tree in trees.items()}
    results = {"repeat": args.repeat, "steps": args.steps, "trees": {k: str(v) for k, v in trees.items()},
               "tree_commits": commits,
               "startup": {name: {**medians(rows), "repetitions": rows} for name, rows in startups.items() if rows},
               "killed_base": killed(recoveries["base_station"]), "killed_sim": killed(recoveries["sim"])}
    if "compared" in trees and not args.no_startup:
        results["first_estimate_ratio"] = (results["startup"]["this"]["first_estimate_s"]
                                           / results["startup"]["compared"]["first_estimate_s"])
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
