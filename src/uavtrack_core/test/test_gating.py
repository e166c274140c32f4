"""The NIS gate and the covariance guard (uavtrack_core.gating) and their use by the Tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from uavtrack_core import gating
from uavtrack_core.agents import TargetTruth, Tracker, UavAgent
from uavtrack_core.scenario import load_scenario, with_formation

SCENARIO = with_formation(load_scenario(), 3)


def test_threshold_is_the_chi2_quantile_with_two_dof():
    for p in (0.5, 0.9, 0.99, 0.9999):
        assert gating.gate_threshold(p) == pytest.approx(chi2.ppf(p, 2), rel=1e-12)
    assert gating.gate_threshold(1.0) == math.inf
    with pytest.raises(ValueError):
        gating.gate_threshold(0.0)


def _one_step(seed=3, corrupt=None, gate_probability=0.9999):
    sc = SCENARIO.with_parameters(**{"filter.gate_probability": gate_probability})
    truth, tracker = TargetTruth(sc, seed), Tracker(sc, "none", seed)
    uavs = [UavAgent(sc, i, seed) for i in range(sc.n_uavs)]
    target = truth.step()
    decision = tracker.plan(np.array([u.position for u in uavs]), np.array([u.heading for u in uavs]))
    z = np.empty(2 * sc.n_uavs)
    for i, u in enumerate(uavs):
        u.fly(decision.headings[i])
        z[i], z[sc.n_uavs + i] = u.measure(target)
    if corrupt is not None:
        z = corrupt(z)
    pos, hdg = np.array([u.position for u in uavs]), np.array([u.heading for u in uavs])
    return tracker, tracker.update(z, pos, hdg)


def test_an_outlier_of_one_uav_is_gated_alone():
    n = SCENARIO.n_uavs

    def corrupt(z):
        z = z.copy()
        z[1] += 50 * math.sqrt(SCENARIO.delay_variance)
        z[n + 1] -= 50 * math.sqrt(SCENARIO.doppler_variance)
        return z
    tracker, result = _one_step(corrupt=corrupt)
    assert tracker.last_gated.tolist() == [1]
    assert result.used.tolist() == [0, 2]
    assert tracker.gated_total == 1


def test_a_nan_pair_is_gated_and_never_reaches_the_update():
    tracker, result = _one_step(corrupt=lambda z: np.where(np.arange(z.size) == 0, np.nan, z))
    assert tracker.last_gated.tolist() == [0]
    assert np.all(np.isfinite(result.state)) and np.all(np.isfinite(result.covariance))


def test_clean_measurements_pass_and_the_update_is_the_ungated_one():
    gated, a = _one_step(gate_probability=0.9999)
    _, b = _one_step(gate_probability=1.0)
    assert gated.last_gated.size == 0
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.covariance, b.covariance)


def test_guard_leaves_a_healthy_covariance_alone_and_repairs_a_broken_one():
    p = np.diag([4.0, 3.0, 2.0, 1.0])
    same, repaired = gating.guard_covariance(p)
    assert same is p and not repaired
    bad = p.copy()
    bad[0, 1], bad[1, 0] = 10.0, 9.0            # asymmetric and indefinite
    fixed, repaired = gating.guard_covariance(bad)
    assert repaired
    np.testing.assert_array_equal(fixed, fixed.T)
    np.linalg.cholesky(fixed)
    fixed, repaired = gating.guard_covariance(np.full((4, 4), np.nan))
    assert repaired and np.all(np.isfinite(fixed))
    np.linalg.cholesky(fixed)
