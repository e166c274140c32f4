"""Constant-velocity target: ``x_k = A x_{k-1} + w_{k-1}``, ``w ~ N(0, Q)``, state ``[x, y, vx, vy]``."""

from __future__ import annotations

import numpy as np


def transition_matrix(dt: float) -> np.ndarray:
    """A = [[1,0,dt,0],[0,1,0,dt],[0,0,1,0],[0,0,0,1]]."""
    a = np.eye(4)
    a[0, 2] = a[1, 3] = dt
    return a


def propagate_truth(state: np.ndarray, transition: np.ndarray, noise_factor: np.ndarray,
                    rng: np.random.Generator) -> np.ndarray:
    """One perturbed step ``A x + L n`` with ``L L^T = Q`` and ``n ~ N(0, I)`` drawn from ``rng``."""
    return transition @ state + noise_factor @ rng.standard_normal(4)
