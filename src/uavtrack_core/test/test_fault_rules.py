"""ROS-free rules of issue 5: boundary validation, divergence window, failsafe, fault injection,
liveness, respawn resumption of the noise stream."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from uavtrack_base.fleet import FleetView
from uavtrack_base.health import NisWindow
from uavtrack_base.validation import RANGE_SIGMAS, check_arrival, check_range, doppler_bound, speed_limit
from uavtrack_core import random_streams
from uavtrack_core.scenario import load_scenario
from uavtrack_uav.failsafe import HOLD, step_heading
from uavtrack_uav.faults import FaultInjector, planned_faults

C = math.radians(30)


def test_arrival_reasons():
    ok = dict(frame_id="uav1/base_link", step=5, expected_frame="uav1/base_link", collecting_step=5, future_steps=1)
    assert check_arrival(100.0, 1.0, **ok) is None
    assert check_arrival(math.nan, 1.0, **ok) == "nonfinite"
    assert check_arrival(100.0, math.inf, **ok) == "nonfinite"
    assert check_arrival(100.0, 1.0, **{**ok, "frame_id": "map"}) == "frame"
    assert check_arrival(100.0, 1.0, **{**ok, "step": 4}) == "past"
    assert check_arrival(100.0, 1.0, **{**ok, "step": 6}) is None
    assert check_arrival(100.0, 1.0, **{**ok, "step": 7}) == "future"


def test_range_rules_follow_the_triangle_inequality_and_the_speed_bound():
    p = (300.0, 400.0)                       # |p| = 500
    std = (math.sqrt(80.0), math.sqrt(10.0))
    assert check_range(500.0, 0.0, p, *std, 100.0, 10.0) is None
    assert check_range(500.0 - RANGE_SIGMAS * std[0] - 1.0, 0.0, p, *std, 100.0, 10.0) == "range"
    assert doppler_bound(100.0, 10.0) == 210.0
    assert check_range(900.0, 210.0, p, *std, 100.0, 10.0) is None
    assert check_range(900.0, -(210.0 + RANGE_SIGMAS * std[1] + 1.0), p, *std, 100.0, 10.0) == "range"


def test_the_speed_bound_holds_for_every_truth_the_scenario_draws():
    from uavtrack_core.agents import TargetTruth

    sc = load_scenario()
    assert speed_limit(sc, 0) == sc.max_target_speed == 100.0          # the declared speed is a floor
    bounds = np.array([speed_limit(sc, k) for k in range(3001)])
    assert np.all(np.diff(bounds) >= 0.0) and bounds[3000] > 300.0
    fastest_over = -math.inf
    for seed in range(40):                        # seed 3 passes 100 m/s after about 1,000 steps
        truth = TargetTruth(sc, seed)
        speeds = np.array([np.hypot(*truth.step()[2:]) for _ in range(3000)])
        fastest_over = max(fastest_over, float(np.max(speeds - bounds[1:])))
    assert fastest_over < 0.0


def test_an_outlier_no_honest_target_could_produce_is_still_refused():
    sc = load_scenario()
    p, std = (300.0, 400.0), (math.sqrt(80.0), math.sqrt(10.0))
    for k in (1, 100, 3000):
        limit = doppler_bound(speed_limit(sc, k), sc.uav_speed) + RANGE_SIGMAS * std[1]
        assert check_range(900.0, limit - 1.0, p, *std, speed_limit(sc, k), sc.uav_speed) is None
        assert check_range(900.0, -(limit + 1.0), p, *std, speed_limit(sc, k), sc.uav_speed) == "range"
    assert check_range(900.0, 1.0e4, p, *std, speed_limit(sc, 3000), sc.uav_speed) == "range"


def test_nis_window_flags_only_a_full_window_above_the_quantile():
    w = NisWindow(window=5, probability=0.99)
    for _ in range(4):
        w.push(100.0, 4)
    assert not w.diverging()                  # not full yet
    w.push(100.0, 4)
    assert w.threshold() == pytest.approx(chi2.ppf(0.99, 20))
    assert w.diverging()
    for _ in range(5):
        w.push(4.0, 4)
    assert not w.diverging() and w.mean_normalised == pytest.approx(1.0)


@pytest.mark.parametrize("probability", [0.5, 0.95, 0.99, 0.9999])
def test_nis_window_threshold_is_the_chi_square_quantile_exactly(probability):
    w = NisWindow(window=1, probability=probability)
    for dof in (1, 2, 3, 4, 7, 20, 64, 199, 1280):     # up to 64 UAVs over a window of 10
        w.push(0.0, dof)
        assert w.threshold() == float(chi2.ppf(probability, dof)), dof


def test_failsafe_rule():
    # a command is flown; a non-finite one holds the heading; both reset the count
    assert step_heading(0.1, 0.3, True, None, 2, 3, C) == (0.3, 0, "command")
    assert step_heading(0.1, HOLD, True, 0.3, 2, 3, C) == (0.1, 0, "hold")
    assert step_heading(0.1, math.nan, True, 0.3, 2, 3, C) == (0.1, 0, "hold")
    # without a command: the newest one, until failsafe_steps steps are missed, then orbit at +C
    assert step_heading(0.1, None, False, 0.3, 0, 3, C) == (0.3, 1, "late")
    assert step_heading(0.1, None, False, None, 1, 3, C) == (0.1, 2, "late")
    heading, missed, mode = step_heading(0.1, None, False, 0.3, 2, 3, C)
    assert (missed, mode) == (3, "failsafe") and heading == pytest.approx(0.1 + C)
    heading, _, _ = step_heading(math.pi - 0.1, None, False, None, 5, 3, C)
    assert -math.pi <= heading < math.pi and heading == pytest.approx(-math.pi - 0.1 + C)


def test_fault_injection_draws_a_fixed_block_per_step_and_spares_the_noise_stream():
    faults = {"outlier_probability": 0.2, "outlier_sigmas": 50.0, "nan_probability": 0.1, "dropout_probability": 0.1}
    std = (math.sqrt(80.0), math.sqrt(10.0))
    plan = planned_faults(faults, std, seed=7, index=1, steps=400)
    assert {"outlier", "nan", "dropout"} == set(plan.values())
    assert 0.25 < len(plan) / 400 < 0.45
    # resuming after R steps sees exactly the faults of steps R+1..
    resumed = FaultInjector(faults, std, 7, 1)
    resumed.skip(150)
    tail = {}
    for k in range(151, 401):
        tau, f, kind = resumed.apply(1000.0, 5.0)
        if kind:
            tail[k] = kind
        if kind == "outlier":
            assert abs(abs(tau - 1000.0) - 50 * std[0]) < 1e-9 and abs(abs(f - 5.0) - 50 * std[1]) < 1e-9
        if kind == "nan":
            assert math.isnan(tau) and math.isnan(f)
    assert tail == {k: v for k, v in plan.items() if k > 150}
    # the injector never draws from the measurement stream
    assert random_streams.FAULTS != random_streams.MEASUREMENT
    inactive = FaultInjector(load_scenario().faults, std, 7, 1)
    assert not inactive.active and inactive.apply(1.0, 2.0) == (1.0, 2.0, None)


def test_echo_faults_follow_the_same_draws_and_rules_as_a_measurement():
    faults = {"outlier_probability": 0.2, "outlier_sigmas": 50.0, "nan_probability": 0.1, "dropout_probability": 0.1,
              "delay_bias": 3.0, "doppler_bias": -1.0}
    std = (math.sqrt(80.0), math.sqrt(10.0))
    plan = planned_faults(faults, std, seed=7, index=1, steps=300)
    injector = FaultInjector(faults, std, 7, 1)
    echoes = np.array([[1000.0, 5.0], [2000.0, -7.0], [1500.0, 0.5]])
    seen = {}
    for k in range(1, 301):
        values, kind = injector.apply_echoes(echoes)
        if kind:
            seen[k] = kind
        if kind == "dropout":
            assert values is None
        elif kind == "nan":
            assert values.shape == (1, 2) and np.all(np.isnan(values))
        else:
            shift = values - echoes - (3.0, -1.0)
            expected = (50 * std[0], 50 * std[1]) if kind == "outlier" else (0.0, 0.0)
            assert np.allclose(np.abs(shift), expected, rtol=0, atol=1e-9)
            assert np.allclose(shift, shift[0], rtol=0, atol=1e-9)     # every echo shifted alike
    assert seen == plan and {"outlier", "nan", "dropout"} == set(seen.values())
    empty = {kind: values for values, kind in (injector.apply_echoes(np.zeros((0, 2))) for _ in range(200))}
    assert empty[None].shape == (0, 2) and empty["nan"].shape == (1, 2) and empty["dropout"] is None


def test_skipping_the_noise_stream_resumes_it_exactly():
    a = random_streams.stream(3, random_streams.MEASUREMENT, 0)
    per_step = [a.standard_normal(2) for _ in range(50)]
    b = random_streams.stream(3, random_streams.MEASUREMENT, 0)
    b.standard_normal(2 * 30)
    np.testing.assert_array_equal(b.standard_normal(2), per_step[30])


def test_lockstep_waits_only_for_live_uavs():
    fleet = FleetView(3, 10.0, 1.0, C)
    for i in range(3):
        fleet.report(i, 0, np.zeros(2), 0.0)
    assert fleet.live(1) == [0, 1, 2]
    fleet.report(0, 1, np.zeros(2), 0.0)
    fleet.report(2, 1, np.zeros(2), 0.0)
    assert fleet.live(2) == [0, 2]            # UAV 2 missed step 1
    assert fleet.staleness(1, 2) == 2
    fleet.report(0, 2, np.zeros(2), 0.0)
    fleet.report(2, 2, np.zeros(2), 0.0)
    fleet.report(1, 2, np.ones(2), 0.0)       # it reports again
    assert fleet.live(3) == [0, 1, 2]
    # reports of later steps do not hide an earlier one
    position, _ = fleet.state_at(1, 1)
    np.testing.assert_array_equal(position, [10.0, 0.0])


def test_a_base_that_lags_its_uavs_still_finds_their_states():
    """Realtime: the base closed step 9 while both UAVs had reported up to step 14 (it crashed with
    LookupError when only the last 2 steps were kept); beyond the history kept, the oldest state kept."""
    from uavtrack_base.fleet import HISTORY_STEPS

    fleet = FleetView(2, 10.0, 1.0, C)
    for k in range(15):
        for i in range(2):
            fleet.report(i, k, np.array([float(k), float(i)]), 0.0)
    positions, _ = fleet.states_at(9)
    np.testing.assert_array_equal(positions, [[9.0, 0.0], [9.0, 1.0]])
    newest = 14 + 2 * HISTORY_STEPS + 5
    for k in range(15, newest + 1):
        fleet.report(0, k, np.array([float(k), 0.0]), 0.0)
    kept = sorted(fleet.reports[0])
    # pruned: at least HISTORY_STEPS steps kept behind the newest, at most twice as many reports
    assert kept[0] <= newest - HISTORY_STEPS and len(kept) <= 2 * HISTORY_STEPS
    position, _ = fleet.state_at(0, 3)      # step 3 is gone: the oldest kept
    np.testing.assert_array_equal(position, [float(kept[0]), 0.0])
    assert kept[0] > 3
