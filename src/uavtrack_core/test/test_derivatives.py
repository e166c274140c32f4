"""Analytic derivatives against central finite differences: H, dH/dpsi, and both objectives' gradients."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from uavtrack_core import bistatic
from uavtrack_core.objectives import PROBLEMS
from uavtrack_core.target import transition_matrix
from uavtrack_core.uav import candidate_receivers

SPEED, DT = 10.0, 1.0
VARIANCES = np.array([80.0, 80.0, 10.0, 10.0])
Q = np.diag([10.0, 10.0, 3.0, 3.0])

angles = st.floats(-np.pi, np.pi, allow_nan=False)
# distances span "next to a receiver / the base" (0.5 m) to far field (20 km), log-uniform
distances = st.floats(np.log(0.5), np.log(2.0e4)).map(np.exp)
speeds = st.floats(0.0, 40.0)
seeds = st.integers(0, 2**32 - 1)


def _polar(r, a):
    return np.array([r * np.cos(a), r * np.sin(a)])


def _covariance(rng):
    """A random SPD 4x4 with eigenvalues log-uniform in [1, 1e4]."""
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    return (q * np.exp(rng.uniform(0, np.log(1e4), 4))) @ q.T


@st.composite
def geometries(draw):
    """A target state and two receivers (position, velocity); the target may sit near the base or a receiver."""
    case = draw(st.sampled_from(["generic", "near_base", "near_receiver"]))
    rx = np.stack([_polar(draw(distances), draw(angles)) for _ in range(2)])
    if case == "near_base":
        p = _polar(draw(st.floats(0.5, 5.0)), draw(angles))
    elif case == "near_receiver":
        p = rx[0] + _polar(draw(st.floats(0.5, 5.0)), draw(angles))
    else:
        p = _polar(draw(distances), draw(angles))
    # exactly degenerate r = 0 is excluded; "near" means down to 0.4 m
    assume(np.hypot(*p) >= 0.4 and np.min(np.linalg.norm(p - rx, axis=1)) >= 0.4)
    v = _polar(draw(speeds), draw(angles))
    u = np.stack([_polar(SPEED, draw(angles)) for _ in range(2)])
    return np.concatenate([p, v]), rx, u


def _fd_step(state, rx):
    """Central-difference step well below every range in the problem."""
    r = min(np.hypot(*state[:2]), np.min(np.linalg.norm(state[:2] - rx, axis=1)))
    return 1e-6 * min(r, 1.0)


#: found by hypothesis (thorough profile): a target 0.6 m from both receivers, 17 km out
FAR_NEAR_RECEIVER = (np.array([1.71546340e+04, 6.31103239e-01, 14.0, 0.0]),
                     np.array([[17154.22880929, 0.0], [17154.22880929, 0.0]]),
                     np.array([[10.0, 0.0], [-9.89992497, 1.41120008]]))


@settings(deadline=None)
@given(geometries())
@example(FAR_NEAR_RECEIVER)
def test_jacobian_matches_finite_differences(geometry):
    state, rx, u = geometry
    h = bistatic.jacobian(state, rx, u)
    eps = _fd_step(state, rx)
    fd = np.empty_like(h)
    for j in range(4):
        step = np.zeros(4)
        step[j] = eps
        plus, minus = state + step, state - step
        # divide by the step actually taken: at x = 17 km, x +- 1e-6 m is rounded by ulp(x) ~ 4e-12 m
        fd[:, j] = (bistatic.measure(plus, rx, u) - bistatic.measure(minus, rx, u)) / (plus[j] - minus[j])
    scale = 1.0 + np.max(np.abs(h))
    # roundoff of the difference quotient: ~1e-16 |h(x)| / eps
    roundoff = 1e-15 * np.max(np.abs(bistatic.measure(state, rx, u))) / eps
    np.testing.assert_allclose(fd, h, rtol=1e-6, atol=1e-7 * scale + roundoff)
    # the shared-geometry form used by the EKF agrees with measure/jacobian
    z, h2 = bistatic.measure_and_jacobian(state, rx, u)
    np.testing.assert_allclose(z, bistatic.measure(state, rx, u), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(h2, h, rtol=1e-12, atol=1e-12 * scale)


def test_jacobian_structure_and_batch():
    """Doppler rows' velocity columns equal the delay rows' position columns (paper eqs. 21-22)."""
    rng = np.random.default_rng(4)
    states = np.column_stack([rng.uniform(-5e3, 5e3, (20, 2)), rng.uniform(-20, 20, (20, 2))])
    rx = rng.uniform(-5e3, 5e3, (20, 3, 2))
    u = rng.uniform(-10, 10, (20, 3, 2))
    batch = bistatic.jacobian_batch(states, rx, u)
    for k in range(20):
        h = bistatic.jacobian(states[k], rx[k], u[k])
        np.testing.assert_allclose(batch[k], h, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(h[:3, 2:], 0.0)
        np.testing.assert_allclose(h[3:, 2:], h[:3, :2], rtol=0, atol=1e-15)


@settings(deadline=None)
@given(geometries(), st.lists(angles, min_size=2, max_size=2))
def test_heading_derivative_of_jacobian(geometry, headings):
    state, rx_prev, _ = geometry
    headings = np.array(headings)
    # put the target near where receiver 0 arrives for some draws (the geometry may already be near rx_prev[0])
    pos, vel, dpos, dvel = candidate_receivers(rx_prev, headings, SPEED, DT)
    if np.min(np.linalg.norm(state[:2] - pos, axis=1)) < 0.5 or np.hypot(*state[:2]) < 0.5:
        state = state.copy()
        state[:2] += 3.0
    r = min(np.hypot(*state[:2]), np.min(np.linalg.norm(state[:2] - pos, axis=1)))
    d_delay, d_doppler = bistatic.jacobian_heading_derivative(state, pos, vel, dpos, dvel)
    eps = 1e-6 * min(1.0, r / (SPEED * DT))
    n = 2
    for i in range(n):
        step = np.zeros(n)
        step[i] = eps
        hp = bistatic.jacobian(state, *candidate_receivers(rx_prev, headings + step, SPEED, DT)[:2])
        hm = bistatic.jacobian(state, *candidate_receivers(rx_prev, headings - step, SPEED, DT)[:2])
        fd = (hp - hm) / (2 * eps)
        scale = 1.0 + np.max(np.abs(fd))
        roundoff = 1e-15 * (1.0 + np.max(np.abs(hp))) / eps
        np.testing.assert_allclose(fd[i], d_delay[i], rtol=1e-5, atol=1e-6 * scale + roundoff)
        np.testing.assert_allclose(fd[n + i], d_doppler[i], rtol=1e-5, atol=1e-6 * scale + roundoff)
        # rows of other receivers do not depend on psi_i
        others = [j for j in range(2 * n) if j not in (i, n + i)]
        np.testing.assert_array_equal(fd[others], 0.0)


def _textbook_cost(kind, state, cov, prev, headings):
    pos, vel, _, _ = candidate_receivers(prev, headings, SPEED, DT)
    h = bistatic.jacobian(state, pos, vel)
    a = transition_matrix(DT)
    if kind == "osa":
        b = np.linalg.inv(cov) + h.T @ np.diag(1 / VARIANCES) @ h
        return np.trace(a @ np.linalg.inv(b) @ a.T) + np.trace(Q)
    sign, logdet = np.linalg.slogdet(h @ cov @ h.T + np.diag(VARIANCES))
    assert sign > 0
    return -logdet


UNIT_ROUNDOFF = np.finfo(float).eps / 2


def _rounding_bound(kind, problem, headings, cost, textbook=False):
    """First-order bound on the rounding error of the cost, componentwise (Higham, ch. 3 and 10).

    Both kernels form ``B = P-^-1 + H^T W H`` by sums of ``2N + 1`` terms and invert it through a
    Cholesky factor, whose backward error is ``|E| <= gamma_(n+1) |L||L^T|``, ``|L||L^T| <= sqrt(b_ii b_jj)``.
    So the computed cost is the exact cost of ``B + dB`` with
    ``|dB| <= gamma M``, ``M = |P-^-1| + |W^(1/2) H|^T |W^(1/2) H| + d d^T``, ``d = sqrt(diag B)``,
    ``gamma = (2N + n + 1) u``, and ``|dJ| <= gamma sum_ij |dJ/dB_ij| M_ij`` plus the rounding of the
    final sum: ``dJ/dB = -Z`` (OSA, ``Z = B^-1 A^T A B^-1``), ``-B^-1`` (MEM). Two evaluations differ
    by at most twice that. The textbook form inverts ``P-`` and ``B`` by LU (``gamma`` with ``3n``),
    and MEM's textbook form takes ``log det`` of ``S = H P- H^T + R`` (its own term in ``|S^-1|``).
    """
    n_rows, n = 2 * problem.n, 4
    pos, vel, _, _ = candidate_receivers(problem.prev_positions, headings, SPEED, DT)
    h = bistatic.jacobian(problem.state, pos, vel)
    wh = h / np.sqrt(VARIANCES)[:, None]
    info = problem.info_pred
    b = info + wh.T @ wh
    b_inv = np.linalg.inv(b)
    d = np.sqrt(np.diag(b))
    m = np.abs(info) + np.abs(wh).T @ np.abs(wh) + np.outer(d, d)
    if textbook:  # the textbook's own P-^-1 (unsymmetrised) differs from the kernels' by cond(P-) u |P-^-1|
        m = m + np.linalg.cond(problem.cov) * np.abs(info)
    gamma = ((n_rows + (3 if textbook else 1) * n + 1) * UNIT_ROUNDOFF)
    if kind == "osa":
        ata = transition_matrix(DT).T @ transition_matrix(DT)
        sensitivity = np.sum(np.abs(b_inv @ ata @ b_inv) * m)
        tail = np.sum(np.abs(b_inv * ata)) + abs(cost)
        return 2 * gamma * (sensitivity + tail)
    tail = abs(cost) + abs(problem.log_offset) + abs(np.linalg.slogdet(b)[1])
    total = np.sum(np.abs(b_inv) * m) + tail
    if textbook:
        s = h @ problem.cov @ h.T + np.diag(VARIANCES)
        ds = np.sqrt(np.diag(s))
        ms = np.abs(h) @ np.abs(problem.cov) @ np.abs(h).T + np.diag(VARIANCES) + np.outer(ds, ds)
        total += np.sum(np.abs(np.linalg.inv(s)) * ms) + n * np.linalg.cond(problem.cov)
    return 2 * gamma * total


#: a geometry hypothesis found: target 1 m from the base, both receivers at (1, 0),
#: cond(B) ~ 1e6; the kernels differ by 1.1e-11 relative, inside the rounding bound (2.8e-10 there)
NEAR_BASE = (np.array([-0.35854022, 0.93351428, 30.25, 0.0]), np.array([[1.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)))


@settings(deadline=None)
@given(st.sampled_from(["osa", "mem"]), geometries(), st.lists(angles, min_size=2, max_size=2), seeds)
@example("osa", NEAR_BASE, [2.1875, 2.5], 168)
@example("mem", NEAR_BASE, [2.1875, 2.5], 168)
def test_objective_gradients(kind, geometry, headings, seed):
    state, rx_prev, _ = geometry
    headings = np.array(headings)
    pos = candidate_receivers(rx_prev, headings, SPEED, DT)[0]
    if np.min(np.linalg.norm(state[:2] - pos, axis=1)) < 0.5 or np.hypot(*state[:2]) < 0.5:
        state = state.copy()
        state[:2] += 3.0
    r = min(np.hypot(*state[:2]), np.min(np.linalg.norm(state[:2] - pos, axis=1)))
    cov = _covariance(np.random.default_rng(seed))
    problem = PROBLEMS[kind](state, cov, rx_prev, SPEED, DT, VARIANCES, transition_matrix(DT), Q)

    cost, grad = problem.cost_and_gradient(headings)
    # the cost is the paper's objective, computed the textbook way
    reference = _textbook_cost(kind, state, cov, rx_prev, headings)
    assert abs(cost - reference) <= _rounding_bound(kind, problem, headings, cost, textbook=True)
    # one kernel: the same numbers alone, among other candidates, and in a stack of problems
    assert problem.cost_one(headings) == cost
    others = np.stack([headings + 0.1, headings, headings - 0.2])
    assert problem.cost(others)[1] == cost
    stack = PROBLEMS[kind](np.stack([state + 5.0, state]), np.stack([cov, cov]), np.stack([rx_prev, rx_prev]),
                           SPEED, DT, VARIANCES, transition_matrix(DT), Q)
    evaluation = stack.evaluate(np.stack([others, others]))
    assert evaluation.cost[1, 1] == cost
    np.testing.assert_array_equal(evaluation.gradient(np.array([0, 1]))[1], grad)

    # five-point stencil (truncation O(eps^4)); the cost's own rounding grows with cond(B)
    eps = 1e-4 * min(1.0, r / (SPEED * DT))
    fd = np.empty(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = eps
        f = [problem.cost_one(headings + m * e) for m in (-2, -1, 1, 2)]
        fd[i] = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * eps)
    cond = np.linalg.cond(problem.information(headings))
    roundoff = 1e-15 * cond * (1 + abs(cost)) / eps
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)) + roundoff)
