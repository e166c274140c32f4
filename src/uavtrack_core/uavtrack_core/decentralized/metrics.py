"""The figures of a decentralized run: per UAV, the worst UAV, the spread between them, the traffic.

``per_uav_position_rmse[i] = sqrt(mean_{k=1..T} ||e_{i,k}[:2]||^2)`` of UAV i's own estimate;
``position_rmse`` is the worst UAV's; ``per_uav_nees_mean[i]`` the mean over steps 1..T of
``e^T P_i^-1 e``; ``estimate_spread_mean`` the mean over steps of the largest distance between two
UAVs' position estimates; ``final_position_error`` the worst UAV's; ``diverged`` whether any UAV's final position error exceeds
``metrics.divergence_threshold``. Traffic is per step, over the peer links (``simulation.TeamRun``).
"""

from __future__ import annotations

import numpy as np


def nees(run) -> np.ndarray:
    """``e^T P^-1 e`` per step and UAV, (T+1, N)."""
    return nees_of(run.truth, run.estimates, run.covariances)


def nees_of(truth: np.ndarray, estimates: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """``e^T P^-1 e`` of (T+1, 4) truth against (T+1, N, 4) estimates with (T+1, N, 4, 4) covariances."""
    err = truth[:, None, :] - estimates
    return np.einsum("kni,kni->kn", err, np.linalg.solve(covariances, err[..., None])[..., 0])


def spread(run) -> np.ndarray:
    """Largest distance between two UAVs' position estimates per step, (T+1,)."""
    return spread_of(run.estimates)


def spread_of(estimates: np.ndarray) -> np.ndarray:
    """Largest distance between two position estimates of (T+1, N, 4) per step, (T+1,); NaN estimates
    (a UAV that was down) are left out."""
    p = estimates[..., :2]
    d = p[:, :, None, :] - p[:, None, :, :]
    distance = np.hypot(d[..., 0], d[..., 1])
    return np.nanmax(np.where(np.isfinite(distance), distance, -np.inf), axis=(1, 2)).clip(min=0.0)


def estimate_figures(truth: np.ndarray, estimates: np.ndarray, covariances: np.ndarray,
                     divergence_threshold: float) -> dict:
    """The estimate's figures (the module docstring) of steps 1..T; a UAV's steps without an estimate
    (NaN: it was down) are left out of its own figures, and its final error is its last estimate's."""
    d = truth[1:, None, :2] - estimates[1:, :, :2]
    err = np.hypot(d[..., 0], d[..., 1])
    have = np.isfinite(err)
    per_uav = np.sqrt(np.array([np.mean(err[have[:, i], i] ** 2) if have[:, i].any() else np.nan
                                for i in range(err.shape[1])]))
    values = np.full(err.shape, np.nan)
    if have.any():
        values[have] = nees_of(truth[1:], np.where(have[..., None], estimates[1:], 0.0),
                               np.where(have[..., None, None], covariances[1:], np.eye(4)))[have]
    final = np.array([err[have[:, i], i][-1] if have[:, i].any() else np.nan for i in range(err.shape[1])])
    return {
        "position_rmse": float(np.nanmax(per_uav)),
        "per_uav_position_rmse": per_uav.tolist(),
        "per_uav_nees_mean": [float(np.mean(values[have[:, i], i])) if have[:, i].any() else None
                              for i in range(err.shape[1])],
        "estimate_spread_mean": float(np.mean(spread_of(estimates)[1:])),
        "final_position_error": float(np.nanmax(final)),
        "diverged": bool(not np.all(np.isfinite(final)) or np.any(final > divergence_threshold)),
    }


def team_summary(run, scenario) -> dict:
    """One decentralized run's figures (the module docstring)."""
    counts = run.counts
    return {
        "architecture": "decentralized",
        "controller": run.controller,
        "links": run.links,
        "seed": int(run.seed),
        "steps": int(run.steps),
        **estimate_figures(run.truth, run.estimates, run.covariances, scenario.divergence_threshold),
        "messages_per_step": float(np.mean(run.messages[1:])),
        "bytes_per_step": float(np.mean(run.bytes[1:])),
        "records_per_step": float(np.mean(run.records_sent[1:])),
        "links_heard_fraction": float(np.mean(run.heard[1:].sum(axis=2)) / max(1, run.heard.shape[1] - 1)),
        "fused": [c.fused for c in counts],
        "fused_late": [c.late for c in counts],
        "duplicates": [c.duplicates for c in counts],
        "stale": [c.stale for c in counts],
    }
