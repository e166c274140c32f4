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
    if used is None:
        used = np.arange(n)
        rows = np.arange(2 * n)
        pos, vel, z, variances = rx_pos, rx_vel, measurement, measurement_variances
    else:
        used = np.asarray(used, dtype=int)
        if used.size == 0:
            return Update(state_pred, cov_pred, np.zeros(0), np.zeros((0, 0)), 0.0, used)
        rows = measurement_rows(n, used)
        pos, vel = rx_pos[used], rx_vel[used]
        z, variances = measurement[rows], measurement_variances[rows]
    h, big_h = bistatic.measure_and_jacobian(state_pred, pos, vel)
    y = z - h
    hp = big_h @ cov_pred                       # H P- = (P- H^T)^T
    s = hp @ big_h.T
    m = s.shape[0]
    s.flat[:: m + 1] += variances               # + R (diagonal)
    s = 0.5 * (s + s.T)
    # one solve for the gain and the NIS: S^-1 [H P-, y]
    rhs = np.empty((m, 5))
    rhs[:, :4] = hp
    rhs[:, 4] = y
    sol = np.linalg.solve(s, rhs)
    gain = sol[:, :4].T
    x = state_pred + gain @ y
    i_kh = _EYE4 - gain @ big_h
    kr = gain * variances
    p = i_kh @ cov_pred @ i_kh.T + kr @ gain.T
    p = 0.5 * (p + p.T)
    nis = float(y @ sol[:, 4])
    return Update(x, p, y, s, nis, used)
