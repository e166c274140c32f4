"""Outlier gate and covariance guard of the EKF (ROS-free; the Tracker applies both).

Gate (per UAV, so one bad receiver does not discard the others): UAV i's pair
``y_i = (tau_i, f_i) - h_i(x-)`` is rejected when
``NIS_i = y_i^T S_i^-1 y_i > chi2_2^-1(p)``, ``S_i = H_i P- H_i^T + R_i`` (its 2x2
block of S), ``p`` = ``filter.gate_probability``. For 2 dof the quantile is closed
form, ``-2 ln(1 - p)`` (18.42 at p = 0.9999); ``p = 1`` disables the gate.

Covariance guard: P must stay symmetric positive definite. If its Cholesky
factorisation fails (or P is not finite), P is symmetrised and its eigenvalues
floored at ``EIGEN_FLOOR_RELATIVE`` times the largest (at least ``EIGEN_FLOOR_ABSOLUTE``).
A healthy P is returned unchanged (the same object), so fault-free numbers do not move.
"""

from __future__ import annotations

import math

import numpy as np

from . import bistatic

EIGEN_FLOOR_RELATIVE = 1e-9
EIGEN_FLOOR_ABSOLUTE = 1e-9


def gate_threshold(probability: float) -> float:
    """``chi2.ppf(probability, 2)`` = ``-2 ln(1 - probability)`` (inf at probability 1)."""
    if not 0.0 < probability <= 1.0:
        raise ValueError(f"gate probability must be in (0, 1], got {probability}")
    return math.inf if probability >= 1.0 else -2.0 * math.log1p(-probability)


def pair_nis(state_pred: np.ndarray, cov_pred: np.ndarray, measurement: np.ndarray, rx_pos: np.ndarray,
             rx_vel: np.ndarray, measurement_variances: np.ndarray, used) -> np.ndarray:
    """NIS of each UAV in ``used`` alone (2 dof each), at the prediction; NaN input gives NaN."""
    used = np.asarray(used, dtype=int)
    n = rx_pos.shape[0]
    if used.size == 0:
        return np.zeros(0)
    rows = np.concatenate([used, n + used])
    return pair_nis_many(np.asarray(state_pred, dtype=float)[None], np.asarray(cov_pred, dtype=float)[None],
                         np.asarray(measurement, dtype=float)[rows][None], np.asarray(rx_pos, dtype=float)[used][None],
                         np.asarray(rx_vel, dtype=float)[used][None], np.asarray(measurement_variances)[rows])[0]


def pair_nis_many(states_pred, covs_pred, measurements, rx_pos, rx_vel, measurement_variances) -> np.ndarray:
    """``pair_nis`` of a stack of S filters with all their M receivers: (S, M).

    Every UAV's 2x2 block of ``S = H P- H^T + R`` at once, NIS by the closed-form 2x2 inverse.
    """
    h, big_h = bistatic.measure_and_jacobian_many(states_pred, rx_pos, rx_vel)
    m = rx_pos.shape[1]
    hp = big_h @ covs_pred
    s_diag = (hp * big_h).sum(axis=-1)
    s00 = s_diag[:, :m] + measurement_variances[:m]
    s11 = s_diag[:, m:] + measurement_variances[m:]
    s01 = (hp[:, :m] * big_h[:, m:]).sum(axis=-1)
    y0 = measurements[:, :m] - h[:, :m]
    y1 = measurements[:, m:] - h[:, m:]
    with np.errstate(invalid="ignore"):
        return (s11 * y0 * y0 - 2.0 * s01 * y0 * y1 + s00 * y1 * y1) / (s00 * s11 - s01 * s01)


def split_by_gate(used, nis: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(accepted, rejected) UAV indices: rejected where NIS_i > threshold or NIS_i is not finite."""
    used = np.asarray(used, dtype=int)
    ok = np.isfinite(nis) & (nis <= threshold)
    return used[ok], used[~ok]


def guard_covariance(covariance: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(P, repaired)``: P itself if it is finite and Cholesky succeeds, else its SPD repair."""
    p = np.asarray(covariance, dtype=float)
    if np.all(np.isfinite(p)):
        try:
            np.linalg.cholesky(p)
            return covariance, False
        except np.linalg.LinAlgError:
            pass
        sym = 0.5 * (p + p.T)
    else:
        sym = np.where(np.isfinite(p), p, 0.0)
        sym = 0.5 * (sym + sym.T)
    values, vectors = np.linalg.eigh(sym)
    floor = max(EIGEN_FLOOR_ABSOLUTE, EIGEN_FLOOR_RELATIVE * float(np.max(np.abs(values), initial=0.0)))
    repaired = (vectors * np.maximum(values, floor)) @ vectors.T
    return 0.5 * (repaired + repaired.T), True
