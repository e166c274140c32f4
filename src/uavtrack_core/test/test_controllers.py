"""Every controller honours the turn limit (also across the +-pi wrap); search internals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavtrack_core.angles import wrap_angle
from uavtrack_core.controller_registry import PAPER_CONTROLLERS, make_controller
from uavtrack_core.controllers import candidate_offsets
from uavtrack_core.scenario import load_scenario, with_formation
from uavtrack_core.uav import limit_heading

SCENARIO = load_scenario()
CONTROLLERS = {name: make_controller(name, SCENARIO) for name in PAPER_CONTROLLERS}
C = SCENARIO.turn_limit

near_pi = st.one_of(st.floats(np.pi - 0.6, np.pi), st.floats(-np.pi, -np.pi + 0.6))
any_heading = st.floats(-np.pi, np.pi)


@st.composite
def step_states(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    target = np.concatenate([rng.uniform(-8000, 8000, 2), rng.uniform(-25, 25, 2)])
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    cov = (q * np.exp(rng.uniform(0, np.log(5e3), 4))) @ q.T
    positions = target[:2] + rng.uniform(-3000, 3000, (2, 2))
    headings = np.array([draw(near_pi), draw(st.one_of(near_pi, any_heading))])
    return target, cov, positions, headings


@settings(max_examples=40, deadline=None)
@given(step_states(), st.sampled_from(PAPER_CONTROLLERS))
def test_every_controller_honours_the_turn_limit(state, name):
    target, cov, positions, previous = state
    decision = CONTROLLERS[name].choose(target, cov, positions, previous)
    turn = wrap_angle(decision.headings - previous)
    assert np.all(np.abs(turn) <= C + 1e-12), (name, previous, decision.headings)
    # a UAV flies the command exactly: it is inside its own limit, nothing is clamped
    for prev, new in zip(previous, decision.headings):
        flown, clamped = limit_heading(prev, new, C)
        assert not clamped and flown == new
    assert np.all(np.abs(decision.headings) <= np.pi)
    if name == "none":
        np.testing.assert_array_equal(decision.headings, previous)
    else:
        assert np.isfinite(decision.cost) and decision.evaluations >= 1


def test_controllers_turn_across_the_wrap():
    """With the target behind a UAV heading at ~+pi, the search turns through +-pi, within the limit."""
    target = np.array([0.0, -3000.0, 0.0, 0.0])
    cov = np.diag([400.0, 400.0, 25.0, 25.0])
    positions = np.array([[2000.0, 10.0], [2000.0, -10.0]])
    previous = np.array([np.pi - 0.05, -np.pi + 0.05])
    crossed = 0
    for name in ("osa", "mem", "osa-global", "mem-global"):
        new = CONTROLLERS[name].choose(target, cov, positions, previous).headings
        turn = wrap_angle(new - previous)
        assert np.all(np.abs(turn) <= C + 1e-12)
        crossed += int(np.any(np.sign(new) != np.sign(previous)))
    assert crossed >= 1


def test_limit_heading_clamps_through_the_wrap():
    heading, clamped = limit_heading(np.pi - 0.1, -np.pi + 0.1, 0.5)
    assert not clamped and heading == -np.pi + 0.1
    heading, clamped = limit_heading(np.pi - 0.1, -np.pi + 0.8, 0.5)
    assert clamped and heading == pytest.approx(-np.pi + 0.4, abs=1e-12)
    heading, clamped = limit_heading(-np.pi + 0.1, np.pi - 0.9, 0.5)
    assert clamped and heading == pytest.approx(np.pi - 0.4, abs=1e-12)


@pytest.mark.parametrize("kind", ["osa", "mem"])
def test_separable_grid_equals_direct_evaluation(kind):
    rng = np.random.default_rng(3)
    controller = CONTROLLERS[kind + "-global"]
    target = np.array([1500.0, -900.0, -12.0, 17.0])
    cov = np.diag([150.0, 90.0, 20.0, 30.0])
    positions = rng.uniform(-500, 500, (2, 2))
    previous = np.array([3.0, -2.5])
    problem = controller.problem(target, cov, positions)
    axis = np.linspace(-C, C, controller.settings.grid_points)
    offsets = candidate_offsets(2, controller.settings)
    direct = problem.cost(previous + offsets)
    # each UAV's term of B is added in the same order as in a direct evaluation: the same numbers
    np.testing.assert_array_equal(problem.grid_costs(previous, axis), direct)
    assert problem.grid_best(previous, axis)[0] == np.argmin(direct)


@pytest.mark.parametrize("kind", ["osa", "mem"])
def test_gradient_search_ends_at_a_projected_stationary_point(kind):
    """Where the search stops, no feasible first-order descent is left: interior coordinates have a
    small gradient, coordinates at the bound push outwards (KKT of the box [-C, C]^N)."""
    rng = np.random.default_rng(8)
    controller = CONTROLLERS[kind]
    worst = 0.0
    for _ in range(30):
        target = np.concatenate([rng.uniform(-4000, 4000, 2), rng.uniform(-20, 20, 2)])
        cov = np.diag(rng.uniform(20, 500, 4))
        positions = target[:2] + rng.uniform(-1500, 1500, (2, 2))
        previous = rng.uniform(-np.pi, np.pi, 2)
        decision = controller.choose(target, cov, positions, previous)
        problem = controller.problem(target, cov, positions)
        offset = wrap_angle(decision.headings - previous)
        _, grad = problem.cost_and_gradient(previous + offset)
        interior = np.abs(offset) < C - 1e-6
        if np.any(interior):
            worst = max(worst, float(np.max(np.abs(grad[interior]) * 1e-3)))
        at_bound = ~interior
        # at +C the cost must not decrease when increasing the heading: grad <= 0; at -C: grad >= 0
        assert np.all(np.sign(offset[at_bound]) * grad[at_bound] <= 1e-6 * (1 + np.abs(grad[at_bound])))
        # the chosen point is no worse than the previous headings
        assert decision.cost <= problem.cost_one(previous) + 1e-9 * abs(decision.cost)
    # gradient scaled to a milliradian move stays tiny at interior optima
    assert worst < 1e-2


def test_planning_for_the_active_uavs_only():
    """A lost UAV is left out of the objective (it will not measure) and holds its heading; the others
    get exactly what the controller would choose for a team without it."""
    sc = with_formation(load_scenario(), 3)
    target = np.array([1500.0, -800.0, -12.0, 9.0])
    cov = np.diag([300.0, 200.0, 20.0, 30.0])
    positions = np.array([[200.0, 100.0], [-150.0, 250.0], [50.0, -300.0]])
    previous = np.array([0.3, 2.0, -1.2])
    pair = with_formation(load_scenario(), 2)
    for name in ("osa", "mem", "osa-global", "none"):
        full = make_controller(name, sc)
        decision = full.choose(target, cov, positions, previous, active=[0, 2])
        alone = make_controller(name, pair).choose(target, cov, positions[[0, 2]], previous[[0, 2]])
        assert decision.headings[1] == previous[1]
        np.testing.assert_array_equal(decision.headings[[0, 2]], alone.headings)
        assert decision.cost == alone.cost or (np.isnan(decision.cost) and np.isnan(alone.cost))
        np.testing.assert_array_equal(full.choose(target, cov, positions, previous, active=[]).headings, previous)
        # every UAV active is the plain call
        np.testing.assert_array_equal(full.choose(target, cov, positions, previous, active=[0, 1, 2]).headings,
                                      full.choose(target, cov, positions, previous).headings)


@pytest.mark.parametrize("name", ["osa", "mem", "osa-global", "mem-global", "none"])
def test_stacked_choice_equals_each_choice_alone(name):
    """``choose_many`` over S filters gives each the headings, cost and evaluation count of ``choose``
    alone, wherever it sits in the stack (element-wise arithmetic only: no SIMD path depends on S)."""
    rng = np.random.default_rng(11)
    count = 9
    states = np.column_stack([rng.uniform(-3000, 3000, (count, 2)), rng.uniform(-20, 20, (count, 2))])
    covs = np.array([np.diag(rng.uniform(10, 400, 4)) for _ in range(count)])
    positions = states[:, None, :2] + rng.uniform(-1500, 1500, (count, 2, 2))
    previous = rng.uniform(-np.pi, np.pi, (count, 2))
    controller = CONTROLLERS[name]
    alone = [controller.choose(states[i], covs[i], positions[i], previous[i]) for i in range(count)]
    for order in (np.arange(count), rng.permutation(count), np.arange(count)[::-1][:5]):
        many = controller.choose_many(states[order], covs[order], positions[order], previous[order])
        for row, i in enumerate(order):
            np.testing.assert_array_equal(many.headings[row], alone[i].headings)
            assert many.cost[row] == alone[i].cost or (np.isnan(many.cost[row]) and np.isnan(alone[i].cost))
            assert many.evaluations[row] == alone[i].evaluations
