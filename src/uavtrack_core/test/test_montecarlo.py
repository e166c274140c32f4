"""The stacked Monte-Carlo engine flies every seed exactly as ``simulate`` does, whatever the stack."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uavtrack_core import metrics
from uavtrack_core.montecarlo import simulate_seeds, simulate_together
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import simulate

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("controller", ["none", "osa", "mem", "osa-global"])
def test_stacked_seeds_equal_simulate_bit_for_bit(controller):
    scenario = load_scenario()
    seeds = [3, 0, 7]
    runs = simulate_seeds(scenario, controller, seeds, steps=60, shadow="mem-global", shadow_seeds=[0])
    alone = simulate_seeds(scenario, controller, [0], steps=60)
    per_seed = runs.run_metrics(scenario)
    for i, seed in enumerate(seeds):
        run = simulate(scenario, controller, seed=seed, steps=60, shadow="mem-global" if seed == 0 else None)
        np.testing.assert_array_equal(runs.estimate[i], run.estimate)
        np.testing.assert_array_equal(runs.covariance[i], run.covariance)
        np.testing.assert_array_equal(runs.uav_positions[i], run.uav_positions)
        np.testing.assert_array_equal(runs.uav_headings[i], run.uav_headings)
        np.testing.assert_array_equal(runs.cost[i, 1:], run.cost[1:])
        np.testing.assert_array_equal(runs.shadow_cost[i, 1:], run.shadow_cost[1:])
        reference = metrics.run_metrics(run, scenario)
        np.testing.assert_array_equal(per_seed[i].squared_error, reference.squared_error)
        np.testing.assert_array_equal(per_seed[i].pcrlb, reference.pcrlb)
        np.testing.assert_allclose(per_seed[i].nees, reference.nees, rtol=1e-12)
    np.testing.assert_array_equal(alone.estimate[0], runs.estimate[1])


def test_gated_and_repaired_seeds_leave_the_stack_alone():
    """A tight NIS gate rejects some UAV pairs: those seeds take the one-by-one update, the others do not move."""
    scenario = load_scenario().with_parameters(**{"filter.gate_probability": 0.5})
    runs = simulate_seeds(scenario, "osa", [0, 1], steps=40)
    for i, seed in enumerate([0, 1]):
        np.testing.assert_array_equal(runs.estimate[i], simulate(scenario, "osa", seed=seed, steps=40).estimate)


def test_benchmark_per_seed_results_do_not_depend_on_workers(tmp_path):
    docs = []
    for workers, chunk in ((1, 3), (2, 1)):
        out = tmp_path / f"bench{workers}.json"
        done = subprocess.run([sys.executable, str(ROOT / "scripts" / "benchmark_tracking.py"), "--seeds", "3",
                               "--steps", "25", "--workers", str(workers), "--chunk", str(chunk),
                               "--shadow-seeds", "2", "--json", str(out)], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        docs.append(json.loads(out.read_text()))
    one, two = docs
    assert one["workers"] == 1 and two["workers"] == 2
    assert one["per_seed_rmse"] == two["per_seed_rmse"]
    assert all(len(v) == 3 for v in one["per_seed_rmse"].values())
    for name in one["controllers"]:
        for key in ("rmse_mean", "nees_mean", "pcrlb_mean", "final100_rmse"):
            assert one["controllers"][name][key] == two["controllers"][name][key]
    assert one["gradient_vs_global"] == two["gradient_vs_global"]
    assert two["controller_steps"] == 5 * 3 * 25 and two["controller_steps_per_s"] > 0
    assert set(two["cpu_s_per_controller"]) == set(two["controllers"]) and two["cpu_s"] > 0


@pytest.mark.parametrize("controller", ["osa", "mem", "osa-global", "mem-global"])
def test_a_seed_does_not_depend_on_its_stack(controller):
    """Seed 5 alone, first of 7 and last of 7: the same numbers (the search is stacked too)."""
    scenario = load_scenario()
    alone = simulate_seeds(scenario, controller, [5], steps=30)
    first = simulate_seeds(scenario, controller, [5, 1, 2, 3, 4, 6, 8], steps=30)
    last = simulate_seeds(scenario, controller, [9, 1, 2, 3, 4, 6, 5], steps=30)
    for runs, i in ((first, 0), (last, 6)):
        np.testing.assert_array_equal(runs.estimate[i], alone.estimate[0])
        np.testing.assert_array_equal(runs.uav_headings[i], alone.uav_headings[0])
        np.testing.assert_array_equal(runs.cost[i], alone.cost[0])


def test_controllers_flown_together_equal_each_alone():
    """osa and osa-global share one stacked search, none rides along: each controller's seeds are
    its own runs bit for bit, shadows included."""
    scenario = load_scenario()
    seeds = [4, 1]
    together = simulate_together(scenario, ["osa", "none", "osa-global"], seeds, steps=40,
                                 shadows={"osa": "mem-global"}, shadow_seeds=[1])
    assert [runs.controller for runs in together] == ["osa", "none", "osa-global"]
    for runs in together:
        shadow = "mem-global" if runs.controller == "osa" else None
        alone = simulate_seeds(scenario, runs.controller, seeds, steps=40, shadow=shadow, shadow_seeds=[1])
        for field in ("estimate", "covariance", "uav_positions", "uav_headings", "cost", "shadow_cost"):
            np.testing.assert_array_equal(getattr(runs, field), getattr(alone, field))
    assert np.isfinite(together[0].shadow_cost[1, 1:]).all() and np.isnan(together[0].shadow_cost[0]).all()
