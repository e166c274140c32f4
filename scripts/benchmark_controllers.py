#!/usr/bin/env python3
"""Controllers at large N: plan time per step and how far the global search falls from the gradient one.

For each team size N (default formation, the paper's scenario otherwise) and controller, the offline
closed loop runs ``--steps`` steps; each step's plan (predict + choose the headings) is timed alone.
With ``--compare``, the global controller is also evaluated at every state the gradient controller
flies through (not flown), and the relative excess of its objective over the gradient search's is
reported: negative means the global search found a better heading set, positive that its candidate
set (a Sobol set beyond ``global.max_candidates`` grid points) missed what the gradient search found.

Usage: scripts/benchmark_controllers.py [--sizes 2,8,32,64] [--steps 100] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from uavtrack_core.agents import TargetTruth, Tracker, UavAgent
from uavtrack_core.files import write_json_atomic
from uavtrack_core.scenario import load_scenario, with_formation


def closed_loop(scenario, controller: str, steps: int, shadow: str | None = None) -> dict:
    """Plan times (s) of ``controller`` flying ``steps`` steps; with ``shadow``, both objectives per step."""
    seed = scenario.seed
    truth = TargetTruth(scenario, seed)
    uavs = [UavAgent(scenario, i, seed) for i in range(scenario.n_uavs)]
    tracker = Tracker(scenario, controller, seed)
    other = Tracker(scenario, shadow, seed).controller if shadow else None
    n = scenario.n_uavs
    positions = np.array([u.position for u in uavs])
    headings = np.array([u.heading for u in uavs])
    plan_s, costs, shadow_costs, shadow_s = [], [], [], []
    for _ in range(steps):
        target = truth.step()
        started = time.perf_counter()
        decision = tracker.plan(positions, headings)
        plan_s.append(time.perf_counter() - started)
        costs.append(decision.cost)
        if other is not None:
            started = time.perf_counter()
            shadow_costs.append(other.choose(tracker.state_pred, tracker.cov_pred, positions, headings).cost)
            shadow_s.append(time.perf_counter() - started)
        z = np.empty(2 * n)
        for i, uav in enumerate(uavs):
            uav.fly(decision.headings[i])
            z[i], z[n + i] = uav.measure(target)
        positions = np.array([u.position for u in uavs])
        headings = np.array([u.heading for u in uavs])
        tracker.update(z, positions, headings)
    return {"plan_s": np.array(plan_s), "cost": np.array(costs), "shadow_cost": np.array(shadow_costs),
            "shadow_plan_s": np.array(shadow_s)}


def ms(values) -> dict:
    return {"median_ms": float(np.median(values) * 1e3), "p99_ms": float(np.percentile(values, 99) * 1e3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="2,8,32,64")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--global-sizes", default="2,8,32", help="sizes at which the global controllers run")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results = {"steps": args.steps, "sizes": {}}
    global_sizes = {int(v) for v in args.global_sizes.split(",")}
    for n in (int(v) for v in args.sizes.split(",")):
        scenario = with_formation(load_scenario(), n)
        entry = {}
        for name in ("osa", "mem"):
            compare = f"{name}-global" if n in global_sizes else None
            loop = closed_loop(scenario, name, args.steps, shadow=compare)
            entry[name] = ms(loop["plan_s"])
            if compare:
                excess = (loop["shadow_cost"] - loop["cost"]) / np.abs(loop["cost"])
                if name == "mem":   # -log det: compare in nats, not relative to a cost near 0
                    excess = loop["shadow_cost"] - loop["cost"]
                entry[compare] = {**ms(loop["shadow_plan_s"]),
                                  "excess_over_gradient": {"median": float(np.median(excess)),
                                                           "mean": float(np.mean(excess)),
                                                           "fraction_worse": float(np.mean(excess > 1e-9)),
                                                           "unit": "nats" if name == "mem" else "relative"}}
        results["sizes"][f"N{n}"] = entry
        print(f"N={n}: " + ", ".join(f"{k} {v['median_ms']:.2f} ms" for k, v in entry.items()), file=sys.stderr)
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
    results = stamped(results)
    print(json.dumps(results, indent=2))
    if args.json:
        write_json_atomic(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
