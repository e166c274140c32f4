"""osa-rh: the horizon objective's analytic gradient against finite differences; the turn limit; determinism."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavtrack_core import bistatic
from uavtrack_core.angles import wrap_angle
from uavtrack_core.controller_api import model_of
from uavtrack_core.controller_registry import make_controller
from uavtrack_core.montecarlo import simulate_seeds
from uavtrack_core.receding import HorizonProblem
from uavtrack_core.scenario import load_scenario, with_formation
from uavtrack_core.simulation import simulate

SCENARIO = load_scenario()


@st.composite
def horizon_cases(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, 3))
    horizon = draw(st.integers(1, 6))
    target = np.concatenate([rng.uniform(-4000, 4000, 2), rng.uniform(-25, 25, 2)])
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    cov = (q * np.exp(rng.uniform(np.log(5.0), np.log(2e3), 4))) @ q.T
    positions = target[:2] + rng.uniform(-2500, 2500, (n, 2))
    headings = rng.uniform(-np.pi, np.pi, n)
    turns = rng.uniform(-SCENARIO.turn_limit, SCENARIO.turn_limit, (1, n, horizon))
    return target, cov, positions, headings, turns, draw(st.sampled_from(["sum", "terminal", "sum-full", "max-eig"]))


@settings(max_examples=30, deadline=None)
@given(horizon_cases())
def test_horizon_gradient_matches_central_differences(case):
    target, cov, positions, headings, turns, objective = case
    sc = with_formation(SCENARIO, positions.shape[0])
    problem = HorizonProblem(target, cov, positions, headings, model_of(sc), turns.shape[2], objective)
    cost, grad = problem.evaluate(turns, gradient=True)
    step = 1e-5
    numeric = np.zeros_like(turns)
    for index in np.ndindex(*turns.shape):
        up, down = turns.copy(), turns.copy()
        up[index] += step
        down[index] -= step
        numeric[index] = (problem.evaluate(up)[0][0] - problem.evaluate(down)[0][0]) / (2 * step)
    # central differences: truncation ~ step^2 |J'''| (relative 1e-5 of the largest slope allows it),
    # rounding ~ eps |J| / step
    scale = np.max(np.abs(numeric))
    assert np.max(np.abs(grad - numeric)) <= 1e-5 * scale + 1e3 * np.finfo(float).eps * abs(cost[0]) / step


def test_horizon_cost_is_the_ekf_covariance_recursion():
    """The objective equals the summed position trace of the textbook EKF recursion along the planned path."""
    target = np.array([900.0, -900.0, -15.0, 15.0])
    cov = np.diag([100.0, 100.0, 25.0, 25.0])
    turns = np.array([[[0.1, -0.2, 0.3], [0.0, 0.5, -0.5]]])
    problem = HorizonProblem(target, cov, SCENARIO.uav_initial_positions, SCENARIO.uav_initial_headings,
                             model_of(SCENARIO), 3, "sum")
    a, q, r = SCENARIO.transition, SCENARIO.process_noise, np.diag(SCENARIO.measurement_variances)
    x, p_pred, total = target, cov, 0.0
    psi, pos = SCENARIO.uav_initial_headings.copy(), SCENARIO.uav_initial_positions.copy()
    for h in range(3):
        psi = psi + turns[0, :, h]
        c = np.stack([np.cos(psi), np.sin(psi)], axis=1)
        pos = pos + SCENARIO.uav_speed * SCENARIO.dt * c
        big_h = bistatic.jacobian(x, pos, SCENARIO.uav_speed * c)
        gain = p_pred @ big_h.T @ np.linalg.inv(big_h @ p_pred @ big_h.T + r)
        p = (np.eye(4) - gain @ big_h) @ p_pred
        total += p[0, 0] + p[1, 1]
        x, p_pred = a @ x, a @ p @ a.T + q
    assert problem.evaluate(turns)[0][0] == pytest.approx(total, rel=1e-9)


def test_osa_rh_turns_within_the_limit_and_is_deterministic():
    run = simulate(SCENARIO, "osa-rh", seed=1, steps=40)
    again = simulate_seeds(SCENARIO, "osa-rh", [5, 1], steps=40)
    np.testing.assert_array_equal(run.estimate, again.estimate[1])
    turn = wrap_angle(np.diff(run.uav_headings, axis=0))
    assert np.all(np.abs(turn) <= SCENARIO.turn_limit + 1e-12)
    assert run.controller_faults == 0 and run.controller_clamped == 0


def test_osa_rh_plans_for_the_active_uavs_only():
    controller = make_controller("osa-rh", with_formation(SCENARIO, 3))
    target, cov = np.array([900.0, -900.0, -15.0, 15.0]), np.diag([100.0, 100.0, 25.0, 25.0])
    positions = np.array([[300.0, 0.0], [0.0, 300.0], [-300.0, 0.0]])
    previous = np.array([0.3, 1.0, -2.0])
    decision = controller.choose(target, cov, positions, previous, active=[0, 2])
    assert decision.headings[1] == previous[1]
    assert np.all(np.abs(wrap_angle(decision.headings - previous)) <= SCENARIO.turn_limit + 1e-12)
    assert np.isfinite(decision.cost) and decision.evaluations > 0


@settings(max_examples=15, deadline=None)
@given(st.lists(horizon_cases(), min_size=2, max_size=4))
def test_stacked_problem_equals_each_situation_bit_for_bit(cases):
    """A stack of situations (simulate_seeds plans its seeds at once) gives each one's own numbers exactly."""
    n, horizon, objective = cases[0][2].shape[0], cases[0][4].shape[2], cases[0][5]
    cases = [c for c in cases if c[2].shape[0] == n and c[4].shape[2] == horizon] or cases[:1]
    model = model_of(with_formation(SCENARIO, n))
    stacked = HorizonProblem(np.array([c[0] for c in cases]), np.array([c[1] for c in cases]),
                             np.array([c[2] for c in cases]), np.array([c[3] for c in cases]), model, horizon, objective)
    turns = np.concatenate([c[4] for c in cases])
    cost, grad = stacked.evaluate(turns, gradient=True, rows=np.arange(len(cases)))
    for i, (target, cov, positions, headings, own_turns, _) in enumerate(cases):
        one = HorizonProblem(target, cov, positions, headings, model, horizon, objective)
        own_cost, own_grad = one.evaluate(own_turns, gradient=True)
        assert own_cost[0] == cost[i]
        np.testing.assert_array_equal(own_grad[0], grad[i])


def test_stacked_problem_needs_rows():
    model = model_of(SCENARIO)
    states = np.array([[900.0, -900.0, -15.0, 15.0]] * 2)
    problem = HorizonProblem(states, np.array([np.eye(4) * 100.0] * 2), np.array([SCENARIO.uav_initial_positions] * 2),
                             np.array([SCENARIO.uav_initial_headings] * 2), model, 2, "sum")
    with pytest.raises(ValueError, match="rows"):
        problem.evaluate(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="objective 'trace'"):
        HorizonProblem(states[0], np.eye(4), SCENARIO.uav_initial_positions, SCENARIO.uav_initial_headings, model, 2, "trace")


def test_given_means_replace_the_prediction():
    """HorizonProblem(means=A^h x-_k) is the default problem; other means change the cost."""
    model = model_of(SCENARIO)
    x = np.array([900.0, -900.0, -15.0, 15.0])
    cov = np.diag([100.0, 100.0, 25.0, 25.0])
    predicted = np.array([np.linalg.matrix_power(SCENARIO.transition, h) @ x for h in range(4)])
    turns = np.array([[[0.1, -0.2, 0.3, 0.0], [0.0, 0.5, -0.5, 0.2]]])
    args = (x, cov, SCENARIO.uav_initial_positions, SCENARIO.uav_initial_headings, model, 4, "sum")
    default = HorizonProblem(*args).evaluate(turns, gradient=True)
    given = HorizonProblem(*args, means=predicted[None]).evaluate(turns, gradient=True)
    np.testing.assert_allclose(given[0], default[0], rtol=1e-12)
    np.testing.assert_allclose(given[1], default[1], rtol=1e-9, atol=1e-12 * np.max(np.abs(default[1])))
    moved = predicted + np.array([300.0, 0.0, 0.0, 0.0])
    assert HorizonProblem(*args, means=moved[None]).evaluate(turns)[0][0] != pytest.approx(default[0][0], rel=1e-6)
