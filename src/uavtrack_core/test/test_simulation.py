"""Reproducibility, the agents driven step by step, and the paper's claims in a small Monte-Carlo."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavtrack_core import metrics
from uavtrack_core.agents import TargetTruth, Tracker, UavAgent
from uavtrack_core.angles import yaw_through_quaternion
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import Run, simulate

SCENARIO = load_scenario()
RECORDED = [f.name for f in dataclasses.fields(Run) if f.name not in ("controller", "seed", "dt", "step_seconds")]


def test_same_seed_same_run_other_seed_different():
    a = simulate(SCENARIO, "mem", seed=21, steps=150)
    b = simulate(SCENARIO, "mem", seed=21, steps=150)
    c = simulate(SCENARIO, "mem", seed=22, steps=150)
    for name in RECORDED:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("truth", "estimate", "measurements", "uav_headings"):
        assert not np.array_equal(getattr(a, name)[1:], getattr(c, name)[1:]), name
    # the shadow controller is evaluated, not flown: the run itself is unchanged
    d = simulate(SCENARIO, "mem", seed=21, steps=150, shadow="mem-global")
    for name in RECORDED:
        if name != "shadow_cost":
            np.testing.assert_array_equal(getattr(a, name), getattr(d, name), err_msg=name)
    assert np.all(np.isfinite(d.shadow_cost[1:]))


def test_agents_stepped_by_hand_equal_the_offline_simulation():
    """What a ROS node sequence does with the same classes gives the offline run bit for bit."""
    seed, steps = 4, 60
    run = simulate(SCENARIO, "osa", seed=seed, steps=steps)
    truth = TargetTruth(SCENARIO, seed)
    uavs = [UavAgent(SCENARIO, i, seed) for i in range(SCENARIO.n_uavs)]
    tracker = Tracker(SCENARIO, "osa", seed)
    positions = np.array([u.position for u in uavs])
    headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
    for k in range(1, steps + 1):
        target = truth.step()
        decision = tracker.plan(positions, headings)
        z = np.empty(4)
        for i, uav in enumerate(uavs):
            uav.fly(yaw_through_quaternion(decision.headings[i]))
            z[i], z[2 + i] = uav.measure(target)
        positions = np.array([u.position for u in uavs])
        headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
        result = tracker.update(z, positions, headings)
        np.testing.assert_array_equal(result.state, run.estimate[k])
        np.testing.assert_array_equal(result.covariance, run.covariance[k])
        np.testing.assert_array_equal(z, run.measurements[k])
    assert sum(u.clamped_commands for u in uavs) == 0


def test_run_summary_of_a_rebuilt_run():
    run = simulate(SCENARIO, "osa", seed=2, steps=120)
    rebuilt = Run(**{f.name: getattr(run, f.name) for f in dataclasses.fields(Run)})
    rebuilt.step_seconds = np.full_like(run.step_seconds, np.nan)   # e.g. not recorded by ROS
    summary = metrics.run_summary(rebuilt, SCENARIO)
    err = run.position_errors()[1:]
    assert summary["position_rmse"] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-12)
    assert summary["final_position_error"] == pytest.approx(float(err[-1]))
    assert summary["nees_mean"] == pytest.approx(float(np.mean(metrics.nees(run)[1:])))
    assert summary["pcrlb_mean"] == pytest.approx(float(np.mean(np.sqrt(metrics.pcrlb(run, SCENARIO)[1:]))))
    assert summary["diverged"] is False
    assert np.isnan(summary["step_ms_median"])


def test_divergence_threshold():
    run = simulate(SCENARIO, "none", seed=0, steps=20)
    final = run.position_errors()[-1]
    assert metrics.diverged(run, threshold=final * 0.99)
    assert not metrics.diverged(run, threshold=final * 1.01)


@pytest.fixture(scope="module")
def monte_carlo():
    seeds, steps = range(8), 300
    return {c: metrics.summarize_runs([simulate(SCENARIO, c, seed=s, steps=steps) for s in seeds], SCENARIO)
            for c in ("none", "osa", "mem")}


def test_uncontrolled_tracking_is_far_worse(monte_carlo):
    assert monte_carlo["none"]["rmse_mean"] >= 5.0 * monte_carlo["osa"]["rmse_mean"]


def test_osa_and_mem_are_essentially_identical(monte_carlo):
    osa, mem = monte_carlo["osa"]["rmse_mean"], monte_carlo["mem"]["rmse_mean"]
    assert abs(osa - mem) <= 0.2 * min(osa, mem)


def test_controlled_filter_is_consistent_and_near_the_bound(monte_carlo):
    osa = monte_carlo["osa"]
    assert 2.0 <= osa["nees_mean"] <= 8.0
    assert 0.7 <= osa["rmse_mean"] / osa["pcrlb_mean"] <= 1.4
    assert osa["diverged_fraction"] == 0.0
    assert osa["rmse"].shape == (301,) and osa["pcrlb"].shape == (301,)
