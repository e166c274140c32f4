#!/usr/bin/env python3
"""The cost of the secure transport: lockstep ``run_system`` plain vs ``--secure``, in the
same run, interleaved (figures, not assertions).

For each layout, ``--repeat`` rounds of a plain run (the default transport: shared memory on one
host) and a secure run (TCPv4 + TLS only, a new keystore each time), medians reported: loop steps/s
(first to last estimate), command to first estimate (the secure one includes making the keystore and
TCP discovery), CPU s per step by process kind, and the ratios secure / plain.

Usage: scripts/benchmark_secure.py [--json OUT] [--repeat 3] [--steps 300] [--layouts 2:2,8:1]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
from pathlib import Path

from uavtrack_core.files import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]

_spec = importlib.util.spec_from_file_location("benchmark_system", ROOT / "scripts" / "benchmark_system.py")
benchmark_system = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(benchmark_system)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    parser.add_argument("--repeat", type=int, default=3, help="interleaved rounds (medians reported)")
    parser.add_argument("--steps", type=int, default=300, help="lockstep steps per run")
    parser.add_argument("--layouts", default="2:2,8:1", help="N:K pairs (N UAVs in K processes)")
    args = parser.parse_args()
    layouts = [tuple(int(v) for v in item.split(":")) for item in args.layouts.split(",")]
    results = []
    with tempfile.TemporaryDirectory(prefix="uavtrack-bench-secure-") as tmp:
        for n, k in layouts:
            runs = {"plain": [], "secure": []}
            for r in range(args.repeat):
                for variant, extra in (("plain", ()), ("secure", ("--secure",))):
                    out = Path(tmp) / f"n{n}k{k}_{variant}_{r}"
                    figures = benchmark_system.system_run(n, k, args.steps, out, "--no-plots", *extra)
                    transport = figures["summary"]["transport"]["transport"]
                    assert transport == ("TCPv4+TLS" if extra else "default"), transport
                    runs[variant].append(figures)
                    print(f"N={n} K={k} {variant:6s} round {r + 1}: {figures['loop_steps_per_s']:.1f} steps/s, "
                          f"first estimate {figures['command_to_first_estimate_s']:.2f} s", file=sys.stderr)
            plain = benchmark_system.median_figures(runs["plain"])
            secure = benchmark_system.median_figures(runs["secure"])
            results.append({
                "uavs": n, "uav_processes": k, "steps": args.steps, "repetitions": args.repeat,
                "plain": plain, "secure": secure,
                "secure_over_plain_loop_rate": secure["loop_steps_per_s"] / plain["loop_steps_per_s"],
                "secure_minus_plain_first_estimate_s": (secure["command_to_first_estimate_s"]
                                                        - plain["command_to_first_estimate_s"]),
                "loop_steps_per_s_each_round": {v: [f["loop_steps_per_s"] for f in runs[v]] for v in runs},
            })
    report = {"benchmark": "secure transport vs default, lockstep", "results": results}
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
    report = stamped(report)
    text = json.dumps(report, indent=2)
    print(text)
    if args.json is not None:
        write_json_atomic(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
