#!/usr/bin/env python3
"""Start many short secure runs, a few at a time, and count the ones whose start-up stalled.

The yardstick of the Fast DDS dead-link race (docs/secure.md): each run is
``run_system.py --secure --steps S --no-plots --quiet`` on a domain of its own; the figures are the
exit codes, the failure reasons, the runs with a step timeout (a UAV whose data never came: the run
completes without it), and the medians of the start-up timings. JSON on stdout (and --json).

    .venv/bin/python scripts/stress_secure.py --runs 60 --parallel 2 --json runs/stress_secure.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from uavtrack_core.files import write_json_atomic
from uavtrack_tools.ros.domains import claim_domain_id

ROOT = Path(__file__).resolve().parents[1]


def one_run(index: int, args, workdir: Path) -> dict:
    out = workdir / f"run{index}"
    with claim_domain_id() as claim:
        started = time.monotonic()
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_system.py"), "--secure", "--domain-id",
                               str(claim.domain_id), "--steps", str(args.steps), "--no-plots", "--quiet",
                               "--startup-timeout", str(args.startup_timeout), "--out", str(out)],
                              capture_output=True, text=True)
        wall = time.monotonic() - started
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    return {"run": index, "exit_code": proc.returncode, "wall_s": round(wall, 2),
            "reason": summary.get("reason", "") or (proc.stderr.strip().splitlines() or [""])[-1],
            "timings": {k: v for k, v in summary.get("timings", {}).items() if k.endswith("_s")},
            "dead_links": summary.get("fault_counts", {}).get("dead_link", 0),
            # a UAV that never got its data: the run completes without it (a step timeout, then stale)
            "step_timeouts": summary.get("fault_counts", {}).get("step_timeout", 0)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=40)
    p.add_argument("--parallel", type=int, default=2)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--startup-timeout", type=float, default=60.0)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="uavtrack-stress-") as tmp, ThreadPoolExecutor(args.parallel) as pool:
        runs = list(pool.map(lambda i: one_run(i, args, Path(tmp)), range(args.runs)))
    stalled = [r for r in runs if r["exit_code"] != 0 and "did not become complete" in r["reason"]]

    def median(key):
        values = [r["timings"][key] for r in runs if key in r["timings"]]
        return round(statistics.median(values), 2) if values else None

    result = {"runs": len(runs), "complete": sum(r["exit_code"] == 0 for r in runs), "stalled": len(stalled),
              "other_failures": [r for r in runs if r["exit_code"] != 0 and r not in stalled],
              "dead_links_healed": sum(r["dead_links"] for r in runs),
              "runs_with_a_step_timeout": [r for r in runs if r["step_timeouts"]],
              "median_children_started_s": median("children_started_s"),
              "median_graph_visible_s": median("graph_visible_s"), "median_first_estimate_s": median("first_estimate_s"),
              "stalls": stalled, "parallel": args.parallel, "steps": args.steps}
    print(json.dumps(result, indent=2))
    if args.json:
        write_json_atomic(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
