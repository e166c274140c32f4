"""Constant-velocity target: ``x_k = A x_{k-1} + w_{k-1}``, ``w ~ N(0, Q)``, state ``[x, y, vx, vy]``."""

from __future__ import annotations

import math

import numpy as np

#: the probability, per target and step, that the perturbed target is faster than ``speed_bound``
SPEED_TAIL_PROBABILITY = 1e-15


def transition_matrix(dt: float) -> np.ndarray:
    """A = [[1,0,dt,0],[0,1,0,dt],[0,0,1,0],[0,0,0,1]]."""
    a = np.eye(4)
    a[0, 2] = a[1, 3] = dt
    return a


def propagate_truth(state: np.ndarray, transition: np.ndarray, noise_factor: np.ndarray,
                    rng: np.random.Generator) -> np.ndarray:
    """One perturbed step ``A x + L n`` with ``L L^T = Q`` and ``n ~ N(0, I)`` drawn from ``rng``."""
    return transition @ state + noise_factor @ rng.standard_normal(4)


def speed_bound(initial_velocity, process_noise_diag, step: int, tail: float = SPEED_TAIL_PROBABILITY) -> float:
    """A speed the perturbed target exceeds at ``step`` with probability at most ``tail``:
    ``|v_0| + sqrt(2 ln(1 / tail) k q)``, ``q`` the larger velocity variance of Q.

    The velocity is a random walk, ``v_k - v_0 ~ N(0, k diag(q_vx, q_vy))``, unbounded however small Q is;
    a 2-D Gaussian of variance at most ``k q`` per axis leaves the disc of radius ``r`` with probability at
    most ``exp(-r^2 / (2 k q))`` (equal for the isotropic one, which it is dominated by)."""
    q = max(float(process_noise_diag[2]), float(process_noise_diag[3]), 0.0)
    v0 = math.hypot(float(initial_velocity[0]), float(initial_velocity[1]))
    return v0 + math.sqrt(2.0 * math.log(1.0 / tail) * max(step, 0) * q)
