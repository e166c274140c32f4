"""Extended Kalman filter for the constant-velocity target with bistatic measurements.

predict: ``x- = A x``, ``P- = A P A^T + Q``.
update:  ``S = H P- H^T + R``, ``K = P- H^T S^-1``, ``x = x- + K y``, and the Joseph form
``P = (I - K H) P- (I - K H)^T + K R K^T`` (symmetric, positive definite in floating point).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bistatic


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
    """Time update ``(A x, A P A^T + Q)``."""
    return transition @ state, transition @ covariance @ transition.T + process_noise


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
    used = np.arange(n) if used is None else np.asarray(used, dtype=int)
    if used.size == 0:
        return Update(state_pred, cov_pred, np.zeros(0), np.zeros((0, 0)), 0.0, used)
    rows = measurement_rows(n, used)
    pos, vel = rx_pos[used], rx_vel[used]
    h = bistatic.measure(state_pred, pos, vel)
    big_h = bistatic.jacobian(state_pred, pos, vel)
    r = np.diag(measurement_variances[rows])
    y = measurement[rows] - h
    ph_t = cov_pred @ big_h.T
    s = big_h @ ph_t + r
    s = 0.5 * (s + s.T)
    gain = np.linalg.solve(s, ph_t.T).T
    x = state_pred + gain @ y
    i_kh = np.eye(4) - gain @ big_h
    p = i_kh @ cov_pred @ i_kh.T + gain @ r @ gain.T
    p = 0.5 * (p + p.T)
    nis = float(y @ np.linalg.solve(s, y))
    return Update(x, p, y, s, nis, used)
