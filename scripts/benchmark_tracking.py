#!/usr/bin/env python3
"""Monte-Carlo comparison of the heading controllers on the paper scenario.

    benchmark_tracking.py --seeds N --steps T --json OUT [--workers W] [--plots DIR] [--shadow-seeds S]

Every (controller, seed) run is an offline ``simulate`` in a process pool. Per
controller: ``rmse_mean`` (time average over k = 1..T of the RMSE over seeds),
``nees_mean``, ``pcrlb_mean`` (time average of ``sqrt(mean over seeds of tr([J_k^-1]_pos))``),
``diverged_fraction``, ``final100_rmse`` (RMSE over the last 100 steps) and the
base's per-step compute (``Run.step_seconds``) median and 99th percentile.

Gradient against global search: the RMSE gap (osa vs osa-global, mem vs
mem-global) and the cost gap: the osa (mem) runs of the first ``--shadow-seeds``
seeds are flown with ``shadow="osa-global"`` (``"mem-global"``), which evaluates
the global controller at every state of the gradient run; reported are the
median and mean relative excess ``(J_grad - J_glob) / |J_glob|`` for osa and the
excess ``J_grad - J_glob`` in ``-log det S`` [nats] for mem.
"""

from __future__ import annotations

from uavtrack_core.files import write_json_atomic as _write_json

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from uavtrack_core import metrics
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import simulate

CONTROLLERS = ("none", "osa", "mem", "osa-global", "mem-global")
SHADOWS = {"osa": "osa-global", "mem": "mem-global"}
COST_ORDER = {"osa-global": 0, "mem-global": 1, "osa": 2, "mem": 3, "none": 4}

_SCENARIO = None


def _init(scenario_path):
    global _SCENARIO
    _SCENARIO = load_scenario(scenario_path)


def _task(args):
    controller, seed, steps, shadow = args
    run = simulate(_SCENARIO, controller, seed=seed, steps=steps, shadow=shadow)
    shadow_pair = (run.cost[1:].copy(), run.shadow_cost[1:].copy()) if shadow else None
    return controller, seed, metrics.run_metrics(run, _SCENARIO), shadow_pair


def _finite(value):
    """NaN/inf become null (strict JSON)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def cost_gap(pairs, relative: bool) -> dict:
    grad = np.concatenate([p[0] for p in pairs])
    glob = np.concatenate([p[1] for p in pairs])
    ok = np.isfinite(grad) & np.isfinite(glob)
    excess = grad[ok] - glob[ok]
    if relative:
        excess = excess / np.abs(glob[ok])
    return {
        "seeds": len(pairs),
        "steps_compared": int(ok.sum()),
        "median": float(np.median(excess)),
        "mean": float(np.mean(excess)),
        "p95": float(np.percentile(excess, 95)),
        "max": float(np.max(excess)),
        "fraction_gradient_worse": float(np.mean(excess > 1e-9)),
        # beyond the search tolerance's own noise (gradient.tolerance = 1e-6 rad)
        "fraction_gradient_worse_1e-6": float(np.mean(excess > 1e-6)),
        "fraction_gradient_better": float(np.mean(excess < -1e-9)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--shadow-seeds", type=int, default=10,
                        help="seeds whose osa/mem runs also evaluate the global controller (cost gap)")
    parser.add_argument("--scenario", type=Path, default=None, help="params file (default: the paper scenario)")
    parser.add_argument("--plots", type=Path, default=None, help="write the Monte-Carlo RMSE plot here")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 1 or args.workers < 1:
        parser.error("--seeds, --steps and --workers must be positive")

    scenario = load_scenario(args.scenario)
    shadow_seeds = min(args.shadow_seeds, args.seeds)
    tasks = []
    for controller in CONTROLLERS:
        for seed in range(args.seeds):
            shadow = SHADOWS.get(controller) if seed < shadow_seeds else None
            tasks.append((controller, seed, args.steps, shadow))
    # longest first, for load balance
    tasks.sort(key=lambda t: (t[3] is None, COST_ORDER[t[0]], t[1]))

    started = time.perf_counter()
    results = {c: [] for c in CONTROLLERS}
    shadow_pairs = {c: [] for c in SHADOWS}
    if args.workers == 1:
        _init(args.scenario)
        outputs = map(_task, tasks)
        for controller, seed, run_metrics, pair in outputs:
            results[controller].append(run_metrics)
            if pair is not None:
                shadow_pairs[controller].append(pair)
    else:
        with ProcessPoolExecutor(max_workers=args.workers, initializer=_init, initargs=(args.scenario,)) as pool:
            for controller, seed, run_metrics, pair in pool.map(_task, tasks, chunksize=2):
                results[controller].append(run_metrics)
                if pair is not None:
                    shadow_pairs[controller].append(pair)
    wall = time.perf_counter() - started

    summaries = {}
    for controller in CONTROLLERS:
        runs = sorted(results[controller], key=lambda m: m.seed)
        summaries[controller] = metrics.summarize_runs(runs, scenario)
    keys = ("rmse_mean", "nees_mean", "pcrlb_mean", "diverged_fraction", "final100_rmse",
            "step_ms_median", "step_ms_p99", "rmse_over_pcrlb", "final_error_median")
    document = {
        "seeds": args.seeds,
        "steps": args.steps,
        "wall_s": round(wall, 3),
        "workers": args.workers,
        "controllers": {c: {k: summaries[c][k] for k in keys} for c in CONTROLLERS},
    }
    osa, mem, none = summaries["osa"], summaries["mem"], summaries["none"]
    document["gradient_vs_global"] = {
        "rmse": {
            name: {"gradient": summaries[name]["rmse_mean"], "global": summaries[name + "-global"]["rmse_mean"],
                   "relative_gap": summaries[name]["rmse_mean"] / summaries[name + "-global"]["rmse_mean"] - 1.0}
            for name in ("osa", "mem")
        },
        "cost": {
            "osa_relative_excess": cost_gap(shadow_pairs["osa"], relative=True) if shadow_pairs["osa"] else None,
            "mem_neglogdet_excess_nats": cost_gap(shadow_pairs["mem"], relative=False) if shadow_pairs["mem"] else None,
        },
    }
    document["goals"] = {
        "osa_rmse_over_pcrlb_le_1.15": osa["rmse_over_pcrlb"] <= 1.15,
        "mem_rmse_over_pcrlb_le_1.15": mem["rmse_over_pcrlb"] <= 1.15,
        "osa_nees_in_3.5_4.5": 3.5 <= osa["nees_mean"] <= 4.5,
        "mem_nees_in_3.5_4.5": 3.5 <= mem["nees_mean"] <= 4.5,
        "none_rmse_ge_20x_osa": none["rmse_mean"] >= 20.0 * osa["rmse_mean"],
        "none_over_osa_rmse": none["rmse_mean"] / osa["rmse_mean"],
        "osa_over_mem_rmse": osa["rmse_mean"] / mem["rmse_mean"],
        "wall_le_60s": wall <= 60.0,
    }
    _write_json(args.json, document)

    header = f"{'controller':<11} {'rmse':>9} {'pcrlb':>8} {'rmse/crlb':>9} {'nees':>9} {'div':>5} {'last100':>9} {'ms med':>7} {'ms p99':>7}"
    print(f"{args.seeds} seeds x {args.steps} steps, {args.workers} workers, {wall:.1f} s")
    print(header)
    for c in CONTROLLERS:
        s = summaries[c]
        print(f"{c:<11} {s['rmse_mean']:9.2f} {s['pcrlb_mean']:8.2f} {s['rmse_over_pcrlb']:9.3f} {s['nees_mean']:9.2f} "
              f"{s['diverged_fraction']:5.2f} {s['final100_rmse']:9.2f} {s['step_ms_median']:7.3f} {s['step_ms_p99']:7.3f}")
    gap = document["gradient_vs_global"]
    for name in ("osa", "mem"):
        print(f"rmse {name} / {name}-global - 1 = {gap['rmse'][name]['relative_gap']:+.4f}")
    if gap["cost"]["osa_relative_excess"]:
        g = gap["cost"]["osa_relative_excess"]
        print(f"osa cost excess over global (relative): median {g['median']:.3e} mean {g['mean']:.3e} "
              f"p95 {g['p95']:.3e} worse on {100 * g['fraction_gradient_worse']:.1f}% of steps "
              f"(by > 1e-6: {100 * g['fraction_gradient_worse_1e-6']:.2f}%; {g['seeds']} seeds)")
    if gap["cost"]["mem_neglogdet_excess_nats"]:
        g = gap["cost"]["mem_neglogdet_excess_nats"]
        print(f"mem -logdet excess over global [nats]: median {g['median']:.3e} mean {g['mean']:.3e} "
              f"p95 {g['p95']:.3e} worse on {100 * g['fraction_gradient_worse']:.1f}% of steps "
              f"(by > 1e-6: {100 * g['fraction_gradient_worse_1e-6']:.2f}%; {g['seeds']} seeds)")
    print(f"wrote {args.json}")

    if args.plots is not None:
        from uavtrack_core.plots import plot_monte_carlo

        paths = plot_monte_carlo({c: summaries[c] for c in CONTROLLERS}, args.plots, dt=scenario.dt)
        for path in paths:
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
