#!/usr/bin/env python3
"""How much can planning ahead buy at best? A clairvoyant receding horizon against osa's paths.

    probe_receding_bound.py --json OUT [--seeds S] [--steps T] [--horizon H ...] [--iterations I] [--starts K]

For seeds 0..S-1, osa is flown (``simulate_seeds``). On the same true target trajectories, the
``osa-rh`` search then plans with perfect knowledge: the horizon's target states are the true
future states (``HorizonProblem(means=...)``) and its covariance is the PCRLB recursion at the
truth (the EKF recursion without linearisation error). The filter here is efficient
(RMSE/PCRLB about 1), so the PCRLB of the paths flown says what a controller could reach; the
figure reported is the time average of ``sqrt(mean over seeds of tr J^-1_pos)`` (the benchmark's
``pcrlb_mean``) and the per-seed ratios against osa's own paths.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from uavtrack_core import bistatic, metrics
from uavtrack_core.angles import wrap_angle
from uavtrack_core.controller_api import model_of
from uavtrack_core.files import write_json_atomic
from uavtrack_core.montecarlo import simulate_seeds
from uavtrack_core.receding import HorizonProblem, RecedingHorizonController
from uavtrack_core.scenario import load_scenario
from uavtrack_core.uav import heading_vector


def clairvoyant_paths(scenario, truth: np.ndarray):
    """UAV positions (S, T+1, N, 2) and headings (S, T+1, N) flown by the clairvoyant planner."""
    model = model_of(scenario)
    horizon, objective = scenario.receding_horizon, scenario.receding_objective
    count, steps = truth.shape[0], truth.shape[1] - 1
    planner = RecedingHorizonController(model)
    memory = [None] * count
    future = np.concatenate([truth, np.repeat(truth[:, -1:], horizon, axis=1)], axis=1)
    n = scenario.n_uavs
    pos = np.empty((count, steps + 1, n, 2))
    hd = np.empty((count, steps + 1, n))
    pos[:, 0], hd[:, 0] = scenario.uav_initial_positions, scenario.uav_initial_headings
    a, q, w = scenario.transition, scenario.process_noise, 1.0 / scenario.measurement_variances
    j_inv = np.broadcast_to(scenario.initial_covariance, (count, 4, 4)).copy()
    for k in range(1, steps + 1):
        prior = a @ j_inv @ a.T + q
        problem = HorizonProblem(truth[:, k], prior, pos[:, k - 1], hd[:, k - 1], model, horizon, objective,
                                 means=future[:, k:k + horizon])
        turns, _, _ = planner.search(problem, memory)
        memory = list(turns)
        hd[:, k] = wrap_angle(hd[:, k - 1] + turns[:, :, 0])
        direction = heading_vector(hd[:, k])
        pos[:, k] = pos[:, k - 1] + scenario.uav_speed * scenario.dt * direction
        big_h = bistatic.jacobian_batch(truth[:, k], pos[:, k], scenario.uav_speed * direction)
        j_inv = np.linalg.inv(np.linalg.inv(prior) + np.einsum("kai,a,kaj->kij", big_h, w, big_h))
        j_inv = 0.5 * (j_inv + np.swapaxes(j_inv, 1, 2))
    return pos, hd


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--horizon", type=int, nargs="+", default=[1, 3, 10])
    parser.add_argument("--iterations", type=int, default=None, help="receding.iterations (default: the scenario's)")
    parser.add_argument("--starts", type=int, default=None, help="receding.starts (default: the scenario's)")
    parser.add_argument("--scenario", type=Path, default=None, help="params file (default: the paper scenario)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 1 or min(args.horizon) < 1:
        parser.error("--seeds, --steps and --horizon must be positive")
    base = load_scenario(args.scenario)
    overrides = {k: v for k, v in (("receding.iterations", args.iterations), ("receding.starts", args.starts))
                 if v is not None}
    osa = simulate_seeds(base, "osa", list(range(args.seeds)), steps=args.steps)
    own = metrics.pcrlb_many(osa.truth, osa.uav_positions, osa.uav_headings, base)
    own_mean = float(np.mean(np.sqrt(own.mean(axis=0))[1:]))
    own_seed = np.sqrt(own[:, 1:].mean(axis=1))
    document = {"seeds": args.seeds, "steps": args.steps, "osa_pcrlb_mean": own_mean, "overrides": overrides,
                "load_average": os.getloadavg()[0], "by_horizon": {}}
    print(f"osa pcrlb_mean {own_mean:.3f} ({args.seeds} seeds x {args.steps} steps)")
    for horizon in args.horizon:
        scenario = base.with_parameters(**{"receding.horizon": horizon, **overrides})
        started = time.process_time()
        pos, hd = clairvoyant_paths(scenario, osa.truth)
        bound = metrics.pcrlb_many(osa.truth, pos, hd, base)
        value = float(np.mean(np.sqrt(bound.mean(axis=0))[1:]))
        ratio = np.sqrt(bound[:, 1:].mean(axis=1)) / own_seed
        document["by_horizon"][str(horizon)] = {
            "pcrlb_mean": value, "ratio_to_osa": value / own_mean, "per_seed_ratio_mean": float(ratio.mean()),
            "per_seed_ratio_median": float(np.median(ratio)), "win_fraction": float(np.mean(ratio < 1.0)),
            "cpu_s": time.process_time() - started}
        r = document["by_horizon"][str(horizon)]
        print(f"clairvoyant H = {horizon}: pcrlb_mean {value:.3f}, ratio to osa {r['ratio_to_osa']:.4f}, per-seed "
              f"mean {r['per_seed_ratio_mean']:.4f} median {r['per_seed_ratio_median']:.4f}, wins "
              f"{100 * r['win_fraction']:.0f}% ({r['cpu_s']:.0f} s CPU)")
    write_json_atomic(args.json, document)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
