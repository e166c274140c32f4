"""The EKF against a textbook Kalman filter, covariance health over a long run, and the PCRLB recursion."""

from __future__ import annotations

import numpy as np
import pytest

from uavtrack_core import bistatic, ekf, metrics
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import simulate
from uavtrack_core.target import transition_matrix


def _textbook_kf_step(x, p, z, a, q, c, r):
    """Predict-update of a linear Kalman filter, written the textbook way."""
    x_pred = a @ x
    p_pred = a @ p @ a.T + q
    s = c @ p_pred @ c.T + r
    k = p_pred @ c.T @ np.linalg.inv(s)
    y = z - c @ x_pred
    return x_pred + k @ y, (np.eye(4) - k @ c) @ p_pred, y, s


@pytest.mark.parametrize("used", [None, [0], [1], [0, 1]])
def test_update_with_linear_measurement_equals_kalman_filter(monkeypatch, used):
    """Replace the bistatic model by z = C x + v and compare 30 steps with the textbook filter."""
    rng = np.random.default_rng(11)
    n = 2
    c_full = rng.standard_normal((2 * n, 4))
    rows = ekf.measurement_rows(n, np.arange(n) if used is None else used)
    c_used = c_full[rows]
    # ekf.update asks the model for h(x-) and H at the used receivers only
    monkeypatch.setattr(bistatic, "measure_and_jacobian_many",
                        lambda states, pos, vel: ((c_used @ states[0])[None], c_used.copy()[None]))
    variances = rng.uniform(1.0, 50.0, 2 * n)
    a, q = transition_matrix(1.0), np.diag([10.0, 10.0, 3.0, 3.0])
    x = x_ref = rng.standard_normal(4) * 10
    p = p_ref = np.diag([100.0, 100.0, 25.0, 25.0])
    receivers = np.zeros((n, 2))
    for _ in range(30):
        z = rng.standard_normal(2 * n) * 30
        x_pred, p_pred = ekf.predict(x, p, a, q)
        out = ekf.update(x_pred, p_pred, z, receivers, receivers, variances, used)
        x_ref, p_ref, y_ref, s_ref = _textbook_kf_step(x_ref, p_ref, z[rows], a, q, c_full[rows], np.diag(variances[rows]))
        np.testing.assert_allclose(out.state, x_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.covariance, p_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.innovation, y_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out.innovation_covariance, s_ref, rtol=1e-12)
        assert out.nis == pytest.approx(float(y_ref @ np.linalg.solve(s_ref, y_ref)), rel=1e-9)
        x, p = out.state, out.covariance


def test_update_with_no_uav_returns_prediction():
    x, p = np.array([1000.0, -1000.0, -15.0, 15.0]), np.eye(4)
    out = ekf.update(x, p, np.full(4, np.nan), np.zeros((2, 2)), np.zeros((2, 2)), np.ones(4), used=[])
    np.testing.assert_array_equal(out.state, x)
    np.testing.assert_array_equal(out.covariance, p)
    assert out.nis == 0.0


def test_subset_update_ignores_unused_measurements():
    """NaN in the measurement of an unused UAV does not reach the estimate."""
    x = np.array([1000.0, -1000.0, -15.0, 15.0])
    p = np.diag([100.0, 100.0, 25.0, 25.0])
    pos, vel = np.array([[250.0, 250.0], [200.0, 200.0]]), np.array([[7.0, 7.0], [8.0, 6.0]])
    z = bistatic.measure(x + 5.0, pos, vel)
    z_nan = z.copy()
    z_nan[[1, 3]] = np.nan
    out = ekf.update(x, p, z_nan, pos, vel, np.array([80.0, 80.0, 10.0, 10.0]), used=[0])
    only = ekf.update(x, p, z[[0, 2]], pos[:1], vel[:1], np.array([80.0, 10.0]))
    assert np.all(np.isfinite(out.state))
    np.testing.assert_allclose(out.state, only.state, rtol=1e-13)
    np.testing.assert_allclose(out.covariance, only.covariance, rtol=1e-13)


@pytest.fixture(scope="module")
def long_osa_run():
    scenario = load_scenario()
    return scenario, simulate(scenario, "osa", seed=5, steps=900)


def test_covariance_stays_symmetric_positive_definite(long_osa_run):
    _, run = long_osa_run
    cov = run.covariance
    assert cov.shape == (901, 4, 4)
    np.testing.assert_array_equal(cov, np.swapaxes(cov, 1, 2))
    eigenvalues = np.linalg.eigvalsh(cov)
    assert np.all(eigenvalues > 0.0)
    np.linalg.cholesky(cov)  # raises if any is not positive definite


def test_pcrlb_is_the_information_filter_along_the_truth(long_osa_run):
    """The bound equals the covariance recursion of a Kalman filter linearised at the truth:
    ``P- = A P A^T + Q``, ``P = (I - K H) P- (I - K H)^T + K R K^T`` with H at the true state."""
    scenario, run = long_osa_run
    bound = metrics.pcrlb(run, scenario)
    vel = metrics.receiver_velocities(run, scenario.uav_speed)
    p = scenario.initial_covariance
    expected = [p[0, 0] + p[1, 1]]
    for k in range(1, run.steps + 1):
        _, p_pred = ekf.predict(run.truth[k - 1], p, scenario.transition, scenario.process_noise)
        p = ekf.update(run.truth[k], p_pred, np.zeros(4), run.uav_positions[k], vel[k],
                       scenario.measurement_variances).covariance
        expected.append(p[0, 0] + p[1, 1])
    np.testing.assert_allclose(bound, expected, rtol=1e-7)
    # an efficient filter's own covariance sits near the bound along the same paths
    own = run.covariance[1:, 0, 0] + run.covariance[1:, 1, 1]
    assert 0.8 < np.mean(own) / np.mean(bound[1:]) < 1.25


def test_nees_and_errors_of_a_constructed_run(long_osa_run):
    _, run = long_osa_run
    k = 37
    e = run.truth[k] - run.estimate[k]
    assert metrics.nees(run)[k] == pytest.approx(float(e @ np.linalg.inv(run.covariance[k]) @ e), rel=1e-9)
    assert metrics.position_errors(run)[k] == pytest.approx(float(np.hypot(e[0], e[1])), rel=1e-12)
    np.testing.assert_allclose(metrics.position_errors(run), run.position_errors(), rtol=1e-12)
