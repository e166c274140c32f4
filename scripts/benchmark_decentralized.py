#!/usr/bin/env python3
"""The decentralized team against the centralized base station, offline, on the same seeds.

    benchmark_decentralized.py [--seeds 50] [--steps 900] [--uavs 2,4,8] [--configs all] [--workers W]
                               [--json OUT]

Per team size N (the paper's pair at N = 2, the default formation beyond) and seed: centralized OSA
(``simulation.simulate``) and the decentralized team flying OSA by best response (``simulate_team``)
with full, ring and range links, a ring losing 10% and 30% of its links' steps
(``faults.link_loss_probability``), and a ring relaying 4 hops per step (``team.relay_rounds``), without
and with 30% loss; on request the alternatives of the design (``ALTERNATIVES``). Per
configuration: the paired per-seed ratio of the worst UAV's
time-averaged position RMSE to the centralized run's (mean, median, worst), each UAV's mean NEES (the
lowest and highest UAV's, averaged over seeds), diverged runs (any UAV's final error above
``metrics.divergence_threshold``), the spread between the UAVs' estimates, records fused late, and
the traffic on the peer links per step. The seeds run in a process pool.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from uavtrack_core.decentralized.metrics import team_summary
from uavtrack_core.decentralized.simulation import simulate_team
from uavtrack_core.metrics import run_summary
from uavtrack_core.scenario import load_scenario, with_formation
from uavtrack_core.simulation import simulate

#: configuration -> the team.* keys it sets (centralized: none)
CONFIGS = {
    "centralized": None,
    "full": {"team.links": "full"},
    "ring": {"team.links": "ring"},
    "range": {"team.links": "range"},
    "ring-loss10": {"team.links": "ring", "faults.link_loss_probability": 0.1},
    "ring-loss30": {"team.links": "ring", "faults.link_loss_probability": 0.3},
    "ring-relay4": {"team.links": "ring", "team.relay_rounds": 4},
    "ring-relay4-loss30": {"team.links": "ring", "team.relay_rounds": 4, "faults.link_loss_probability": 0.3},
}
#: the design's alternatives, measured on request (--configs): late records fused only one step late (a
#: ring then never hears beyond its second neighbours), and one or three best-response rounds
ALTERNATIVES = {
    "ring-history1": {"team.links": "ring", "team.history_steps": 1},
    "full-rounds1": {"team.links": "full", "team.best_response_rounds": 1},
    "full-rounds3": {"team.links": "full", "team.best_response_rounds": 3},
}
MAIN = tuple(CONFIGS)
CONFIGS.update(ALTERNATIVES)


def scenario_of(n: int, config: str):
    scenario = load_scenario(controller="osa")
    if n != scenario.n_uavs:
        scenario = with_formation(scenario, n)
    keys = CONFIGS[config]
    return scenario if keys is None else scenario.with_parameters(**{"team.architecture": "decentralized", **keys})


def one(task) -> dict:
    """One seed of one configuration: its figures and its wall time."""
    n, config, seed, steps = task
    scenario = scenario_of(n, config)
    started = time.perf_counter()
    if CONFIGS[config] is None:
        s = run_summary(simulate(scenario, seed=seed, steps=steps), scenario)
        row = {"position_rmse": s["position_rmse"], "nees": [s["nees_mean"]], "diverged": s["diverged"]}
    else:
        run = simulate_team(scenario, seed=seed, steps=steps)
        s = team_summary(run, scenario)
        row = {"position_rmse": s["position_rmse"], "nees": s["per_uav_nees_mean"], "diverged": s["diverged"],
               "spread": s["estimate_spread_mean"], "bytes": s["bytes_per_step"],
               "messages": s["messages_per_step"], "late": sum(s["fused_late"]) / steps / n,
               "heard": s["links_heard_fraction"]}
    return {"uavs": n, "config": config, "seed": seed, "wall_s": time.perf_counter() - started, **row}


def aggregate(rows: list[dict], central: dict) -> dict:
    """The figures of one (N, configuration) over its seeds; ratios paired with the centralized seeds."""
    ratios = np.array([r["position_rmse"] / central[r["seed"]]["position_rmse"] for r in rows])
    nees = np.array([r["nees"] for r in rows])            # (seeds, UAVs)
    per_uav = nees.mean(axis=0)
    out = {
        "runs": len(rows),
        "position_rmse_mean": float(np.mean([r["position_rmse"] for r in rows])),
        "rmse_ratio_mean": float(ratios.mean()),
        "rmse_ratio_median": float(np.median(ratios)),
        "rmse_ratio_max": float(ratios.max()),
        "nees_uav_min": float(per_uav.min()),
        "nees_uav_max": float(per_uav.max()),
        "nees_median": float(np.median(nees)),
        "diverged": int(sum(r["diverged"] for r in rows)),
        "wall_s_per_run": float(np.mean([r["wall_s"] for r in rows])),
    }
    for key in ("spread", "bytes", "messages", "late", "heard"):
        if key in rows[0]:
            out[f"{key}_mean"] = float(np.mean([r[key] for r in rows]))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--steps", type=int, default=900)
    p.add_argument("--uavs", default="2,4,8", help="comma-separated team sizes")
    p.add_argument("--configs", default="all", help=f"comma-separated, of {', '.join(CONFIGS)} (centralized always; "
                   f"all: {', '.join(MAIN)})")
    p.add_argument("--workers", type=int, default=os.cpu_count())
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    configs = list(MAIN) if args.configs == "all" else ["centralized", *args.configs.split(",")]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        p.error(f"unknown configuration {unknown[0]!r} (known: {', '.join(CONFIGS)})")
    sizes = [int(n) for n in args.uavs.split(",")]
    # the longest tasks first, so that the pool's last tasks are short
    tasks = sorted(((n, c, s, args.steps) for n in sizes for c in dict.fromkeys(configs) for s in range(args.seeds)),
                   key=lambda t: (-t[0], t[1] == "centralized", t[2]))
    started = time.monotonic()
    with Pool(args.workers) as pool:
        rows = pool.map(one, tasks, chunksize=1)
    results = {"seeds": args.seeds, "steps": args.steps, "controller": "osa", "wall_s": time.monotonic() - started,
               "cpu_count": os.cpu_count(), "workers": args.workers,
               "load_average": list(os.getloadavg()), "sizes": {}}
    for n in sizes:
        central = {r["seed"]: r for r in rows if r["uavs"] == n and r["config"] == "centralized"}
        results["sizes"][str(n)] = {c: aggregate([r for r in rows if r["uavs"] == n and r["config"] == c], central)
                                    for c in dict.fromkeys(configs)}
    from benchmark_stamp import publish  # scripts/ is on sys.path (the script's own directory)
    publish(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
