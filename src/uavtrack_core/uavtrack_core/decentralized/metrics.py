"""The figures of a decentralized run: per UAV, the worst UAV, the spread between them, the traffic.

``per_uav_position_rmse[i] = sqrt(mean_{k=1..T} ||e_{i,k}[:2]||^2)`` of UAV i's own estimate;
``position_rmse`` is the worst UAV's; ``per_uav_nees_mean[i]`` the mean over steps 1..T of
``e^T P_i^-1 e``; ``estimate_spread_mean`` the mean over steps of the largest distance between two
UAVs' position estimates; ``diverged`` whether any UAV's final position error exceeds
``metrics.divergence_threshold``. Traffic is per step, over the peer links (``simulation.TeamRun``).
"""

from __future__ import annotations

import numpy as np


def nees(run) -> np.ndarray:
    """``e^T P^-1 e`` per step and UAV, (T+1, N)."""
    err = run.truth[:, None, :] - run.estimates
    return np.einsum("kni,kni->kn", err, np.linalg.solve(run.covariances, err[..., None])[..., 0])


def spread(run) -> np.ndarray:
    """Largest distance between two UAVs' position estimates per step, (T+1,)."""
    p = run.estimates[..., :2]
    d = p[:, :, None, :] - p[:, None, :, :]
    return np.hypot(d[..., 0], d[..., 1]).max(axis=(1, 2))


def team_summary(run, scenario) -> dict:
    """One decentralized run's figures (the module docstring)."""
    err = run.position_errors()[1:]
    per_uav = np.sqrt(np.mean(err ** 2, axis=0))
    final = err[-1]
    counts = run.counts
    return {
        "architecture": "decentralized",
        "controller": run.controller,
        "links": run.links,
        "seed": int(run.seed),
        "steps": int(run.steps),
        "position_rmse": float(per_uav.max()),
        "per_uav_position_rmse": per_uav.tolist(),
        "per_uav_nees_mean": np.mean(nees(run)[1:], axis=0).tolist(),
        "estimate_spread_mean": float(np.mean(spread(run)[1:])),
        "diverged": bool(not np.all(np.isfinite(final)) or np.any(final > scenario.divergence_threshold)),
        "messages_per_step": float(np.mean(run.messages[1:])),
        "bytes_per_step": float(np.mean(run.bytes[1:])),
        "records_per_step": float(np.mean(run.records_sent[1:])),
        "links_heard_fraction": float(np.mean(run.heard[1:].sum(axis=2)) / max(1, run.heard.shape[1] - 1)),
        "fused": [c.fused for c in counts],
        "fused_late": [c.late for c in counts],
        "duplicates": [c.duplicates for c in counts],
        "stale": [c.stale for c in counts],
    }
