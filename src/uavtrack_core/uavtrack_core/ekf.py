"""Extended Kalman filter for the constant-velocity target with bistatic measurements.

predict: ``x- = A x``, ``P- = A P A^T + Q``.
update:  ``S = H P- H^T + R``, ``K = P- H^T S^-1``, ``x = x- + K y``, and the Joseph form
``P = (I - K H) P- (I - K H)^T + K R K^T`` (symmetric, positive definite in floating point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bistatic

_EYE4 = np.eye(4)


@dataclass(frozen=True)
class Update:
    """Result of one measurement update."""

    state: np.ndarray        # x (4,)
    covariance: np.ndarray   # P (4, 4)
    innovation: np.ndarray   # y = z - h(x-) (m,)
    innovation_covariance: np.ndarray  # S (m, m)
    nis: float               # y^T S^-1 y
    used: np.ndarray         # indices of the UAVs whose measurements were used


def predict(state: np.ndarray, covariance: np.ndarray, transition: np.ndarray, process_noise: np.ndarray):
    """Time update ``(A x, A P A^T + Q)`` (``predict_many`` of one)."""
    states, covs = predict_many(np.asarray(state, dtype=float)[None], np.asarray(covariance, dtype=float)[None],
                                transition, process_noise)
    return states[0], covs[0]


def predict_many(states: np.ndarray, covariances: np.ndarray, transition: np.ndarray, process_noise: np.ndarray):
    """Time update of a stack of filters, states (S, 4) and covariances (S, 4, 4).

    Every product is a per-slice matmul, so each filter's numbers do not depend on S
    (the Monte-Carlo engine and the Tracker share this code and agree bit for bit).
    """
    return (transition @ states[..., None])[..., 0], transition @ covariances @ transition.T + process_noise


def measurement_rows(n_uavs: int, used) -> np.ndarray:
    """Rows of ``[tau_1..tau_N, f_1..f_N]`` belonging to the UAVs in ``used``."""
    used = np.asarray(used, dtype=int)
    return np.concatenate([used, used + n_uavs])


def update(state_pred: np.ndarray, cov_pred: np.ndarray, measurement: np.ndarray,
           rx_pos: np.ndarray, rx_vel: np.ndarray, measurement_variances: np.ndarray,
           used=None) -> Update:
    """Measurement update with the UAVs ``used`` (default: all).

    ``measurement`` is the full ``[tau_1..tau_N, f_1..f_N]`` (entries of unused UAVs
    are ignored and may be NaN); ``rx_pos``/``rx_vel`` (N, 2) are the receivers'
    states at measurement time; ``measurement_variances`` is diag(R), length 2N.
    With no UAV used, the prediction is returned unchanged (nis = 0).
    """
    n = rx_pos.shape[0]
    if used is None:
        used = np.arange(n)
        pos, vel, z, variances = rx_pos, rx_vel, measurement, measurement_variances
    else:
        used = np.asarray(used, dtype=int)
        if used.size == 0:
            return Update(state_pred, cov_pred, np.zeros(0), np.zeros((0, 0)), 0.0, used)
        rows = measurement_rows(n, used)
        pos, vel = rx_pos[used], rx_vel[used]
        z, variances = measurement[rows], measurement_variances[rows]
    x, p, y, s, nis = update_many(np.asarray(state_pred, dtype=float)[None], np.asarray(cov_pred, dtype=float)[None],
                                  np.asarray(z, dtype=float)[None], np.asarray(pos, dtype=float)[None],
                                  np.asarray(vel, dtype=float)[None], np.asarray(variances, dtype=float))
    return Update(x[0], p[0], y[0], s[0], float(nis[0]), used)


def update_many(states_pred: np.ndarray, covs_pred: np.ndarray, measurements: np.ndarray,
                rx_pos: np.ndarray, rx_vel: np.ndarray, measurement_variances: np.ndarray):
    """Measurement update of a stack of S filters, each with all of its M receivers.

    states (S, 4), covariances (S, 4, 4), measurements (S, 2M), receivers (S, M, 2),
    ``measurement_variances`` diag(R) (2M,). Returns ``(x, P, y, S, nis)`` stacked.
    Per-slice products only: each filter's numbers do not depend on the stack.
    """
    h, big_h = bistatic.measure_and_jacobian_many(states_pred, rx_pos, rx_vel)
    y = measurements - h
    h_t = np.swapaxes(big_h, 1, 2)
    hp = big_h @ covs_pred                      # H P- = (P- H^T)^T
    s = hp @ h_t
    m = s.shape[-1]
    diagonal = np.arange(m)
    s[:, diagonal, diagonal] += measurement_variances    # + R (diagonal)
    s = 0.5 * (s + np.swapaxes(s, 1, 2))
    # one solve for the gain and the NIS: S^-1 [H P-, y]
    sol = np.linalg.solve(s, np.concatenate([hp, y[..., None]], axis=2))
    gain = np.swapaxes(sol[..., :4], 1, 2)      # (S, 4, m)
    x = states_pred + (gain @ y[..., None])[..., 0]
    i_kh = _EYE4 - gain @ big_h
    kr = gain * measurement_variances
    p = i_kh @ covs_pred @ np.swapaxes(i_kh, 1, 2) + kr @ np.swapaxes(gain, 1, 2)
    p = 0.5 * (p + np.swapaxes(p, 1, 2))
    nis = (y * sol[..., 4]).sum(axis=-1)
    return x, p, y, s, nis
