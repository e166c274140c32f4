#!/usr/bin/env python3
"""Monte-Carlo comparison of the heading controllers on the paper scenario.

    benchmark_tracking.py --seeds N --steps T --json OUT [--workers W] [--chunk C] [--plots DIR] [--shadow-seeds S]
                            [--study-dir DIR] [--quiet]

A thin caller of the study engine (``uavtrack_tools.study``, docs/study.md): the controllers over seeds
0..N-1 are one study of one grid point, flown on a Dask LocalCluster of W worker processes (default:
every core) in tasks of a group of controllers and C seeds each (``study.tasks``: the seeds of every
controller of the group flown in lockstep, the filter, flight and controller search stacked). A group
is the built-in controllers that share a search (osa with osa-global, mem with mem-global: one stacked
gradient search for both), the built-in none joining the last; any other controller flies alone. The
default C splits each group's seeds into enough chunks for W tasks at least (a larger stack costs
less per seed, an idle worker costs more; at most ``study.tasks.MAX_AUTO_CHUNK``). Each seed's numbers
equal ``simulate`` of that seed bit for bit, so they do not depend on W, C or the groups. The study's
directory is a temporary one unless ``--study-dir`` keeps it (``uavtrack study report DIR`` then
reports on it). While the tasks run, stderr shows the study's progress (a bar on a terminal, else a
line per 10%; ``--quiet``: nothing). ``controller_steps_per_s`` is (controllers x
seeds x steps) / wall time (the cluster's start included), to compare machines; ``cpu_s`` the tasks' CPU time, which a shared
machine's load does not inflate as much as the wall time, and ``cpu_s_per_group`` (with
``cpu_s_per_controller``: the figure of the group each controller flew in) its split. Per controller: ``rmse_mean`` (time average over k = 1..T of the RMSE over seeds),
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

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from uavtrack_core import metrics
from uavtrack_core.controller_registry import PAPER_CONTROLLERS
from uavtrack_core.files import write_json_atomic as _write_json
from uavtrack_core.scenario import load_scenario
from uavtrack_tools.study import store
from uavtrack_tools.study.engine import run_study
from uavtrack_tools.study.errors import StudyError
from uavtrack_tools.study.spec import spec_from_document
from uavtrack_tools.study.summary import cell_runs
from uavtrack_tools.study.tasks import task_groups

CONTROLLERS = PAPER_CONTROLLERS
SHADOWS = {"osa": "osa-global", "mem": "mem-global"}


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


def study_spec(args, controllers, shadow_seeds: int):
    """The benchmark as a study: one grid point, ``controllers`` on seeds 0..N-1, the shadows on the first seeds."""
    shadows = {c: SHADOWS[c] for c in controllers if c in SHADOWS} if shadow_seeds else {}
    document = {"controllers": list(controllers), "seeds": args.seeds, "steps": args.steps,
                "chunk": args.chunk or "auto", "shadows": shadows, "shadow_seeds": shadow_seeds}
    if args.scenario is not None:
        document["scenario"] = str(args.scenario.resolve())
    return spec_from_document(document)


def read_study(directory: Path, controllers, groups):
    """From the study's results: each controller's RunMetrics in seed order, each shadowed controller's
    (cost, shadow cost) pairs in seed order, and the tasks' CPU seconds per group."""
    table = store.read_results(directory, 0)
    results = {c: cell_runs(table, c) for c in controllers}
    shadow_pairs = {c: [] for c in SHADOWS}
    if "cost" in table.column_names:
        names = table.column("controller").to_pylist()
        valid = table.column("cost").is_valid().to_pylist()
        cost, shadow = store.curves(table, "cost"), store.curves(table, "shadow_cost")
        for i, (name, ok) in enumerate(zip(names, valid)):       # rows in (controller, seed) order
            if ok and name in shadow_pairs:
                shadow_pairs[name].append((cost[i].copy(), shadow[i].copy()))
    cpu = {"+".join(g): 0.0 for g in groups}
    for task in store.task_metadata(directory):
        cpu[task["controllers"]] += task["cpu_s"]
    return results, shadow_pairs, cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="worker processes (default: every core)")
    parser.add_argument("--chunk", type=int, default=None,
                        help="seeds flown together per task (the search is stacked too: more is cheaper per seed); "
                             "default: each group's seeds in as few chunks as give every worker a task")
    parser.add_argument("--controllers", nargs="+", default=list(PAPER_CONTROLLERS),
                        help="controllers to fly (default: the five paper controllers; add osa-rh for the "
                             "receding-horizon one, compared seed by seed with osa)")
    parser.add_argument("--shadow-seeds", type=int, default=10,
                        help="seeds whose osa/mem runs also evaluate the global controller (cost gap)")
    parser.add_argument("--scenario", type=Path, default=None, help="params file (default: the paper scenario)")
    parser.add_argument("--plots", type=Path, default=None, help="write the Monte-Carlo RMSE plot here")
    parser.add_argument("--study-dir", type=Path, default=None,
                        help="keep the study directory here (default: a temporary one, removed)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress on stderr (a bar on a terminal, else a line per 10%% of the runs)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 1 or args.workers < 1 or (args.chunk is not None and args.chunk < 1):
        parser.error("--seeds, --steps, --workers and --chunk must be positive")

    scenario = load_scenario(args.scenario)
    global CONTROLLERS
    CONTROLLERS = tuple(args.controllers)
    groups = task_groups(CONTROLLERS)
    with tempfile.TemporaryDirectory(prefix="benchmark_tracking-") as scratch:
        directory = args.study_dir or Path(scratch) / "study"
        try:
            study = run_study(study_spec(args, CONTROLLERS, min(args.shadow_seeds, args.seeds)), directory,
                              workers=args.workers, progress=not args.quiet)
        except StudyError as exc:
            parser.error(str(exc))
        results, shadow_pairs, cpu = read_study(directory, CONTROLLERS, groups)
        args.chunk = store.read_study(directory)["chunk"]
    wall = study["wall_s"]
    group_of = {c: "+".join(g) for g in groups for c in g}

    summaries = {}
    for controller in CONTROLLERS:
        summaries[controller] = metrics.summarize_runs(results[controller], scenario)
    keys = ("rmse_mean", "nees_mean", "pcrlb_mean", "diverged_fraction", "final100_rmse",
            "step_ms_median", "step_ms_p99", "rmse_over_pcrlb", "final_error_median")
    document = {
        "seeds": args.seeds,
        "steps": args.steps,
        "wall_s": round(wall, 3),
        "workers": args.workers,
        "chunk": args.chunk,
        "cpu_count": os.cpu_count(),
        "controller_steps": len(CONTROLLERS) * args.seeds * args.steps,
        "controller_steps_per_s": len(CONTROLLERS) * args.seeds * args.steps / wall,
        # CPU seconds of the tasks (process time: what a loaded machine's wall time hides), total and per controller
        "cpu_s": round(sum(cpu.values()), 3),
        "cpu_s_per_group": {g: round(v, 3) for g, v in cpu.items()},
        "cpu_s_per_controller": {c: round(cpu[group_of[c]], 3) for c in CONTROLLERS},
        "controllers": {c: {k: summaries[c][k] for k in keys} for c in CONTROLLERS},
        # sqrt(mean over k = 1..T of ||e_k||^2) of each seed, seeds 0..N-1: for paired comparisons
        "per_seed_rmse": {c: [float(np.sqrt(np.mean(m.squared_error[1:]))) for m in results[c]] for c in CONTROLLERS},
    }
    paper = set(PAPER_CONTROLLERS) <= set(CONTROLLERS)
    if paper:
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
            "wall_le_15s": wall <= 15.0,
        }
    if "osa" in CONTROLLERS and "osa-rh" in CONTROLLERS:
        ratio = np.array(document["per_seed_rmse"]["osa-rh"]) / np.array(document["per_seed_rmse"]["osa"])
        rh = summaries["osa-rh"]
        document["receding_vs_osa"] = {
            "rmse_mean_ratio": rh["rmse_mean"] / summaries["osa"]["rmse_mean"],
            "per_seed_ratio_mean": float(np.mean(ratio)),
            "per_seed_ratio_median": float(np.median(ratio)),
            "win_fraction": float(np.mean(ratio < 1.0)),
            "plan_ms_median": rh["step_ms_median"],
            "goal_10_percent_below_osa": rh["rmse_mean"] <= 0.9 * summaries["osa"]["rmse_mean"],
        }
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
    document = stamped(document)
    _write_json(args.json, document)

    header = f"{'controller':<11} {'rmse':>9} {'pcrlb':>8} {'rmse/crlb':>9} {'nees':>9} {'div':>5} {'last100':>9} {'ms med':>7} {'ms p99':>7}"
    print(f"{args.seeds} seeds x {args.steps} steps, {args.workers} workers, {wall:.1f} s "
          f"({document['controller_steps_per_s']:.0f} controller-steps/s; tasks' CPU {document['cpu_s']:.1f} s)")
    print(header)
    for c in CONTROLLERS:
        s = summaries[c]
        print(f"{c:<11} {s['rmse_mean']:9.2f} {s['pcrlb_mean']:8.2f} {s['rmse_over_pcrlb']:9.3f} {s['nees_mean']:9.2f} "
              f"{s['diverged_fraction']:5.2f} {s['final100_rmse']:9.2f} {s['step_ms_median']:7.3f} {s['step_ms_p99']:7.3f}")
    if "receding_vs_osa" in document:
        r = document["receding_vs_osa"]
        print(f"osa-rh vs osa: rmse_mean ratio {r['rmse_mean_ratio']:.4f}, per-seed ratio mean "
              f"{r['per_seed_ratio_mean']:.4f} median {r['per_seed_ratio_median']:.4f}, wins on "
              f"{100 * r['win_fraction']:.0f}% of seeds")
    if paper:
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
