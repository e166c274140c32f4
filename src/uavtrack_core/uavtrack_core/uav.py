"""UAV kinematics and the turn limit (REP-103 headings, radians).

A commanded heading is held for the whole step:
``p_k = p_{k-1} + V dt (cos psi_k, sin psi_k)``, with ``|wrap(psi_k - psi_{k-1})| <= C``.
"""

from __future__ import annotations

import math

import numpy as np


def heading_vector(heading):
    """(cos psi, sin psi), shape (..., 2)."""
    heading = np.asarray(heading, dtype=float)
    return np.stack([np.cos(heading), np.sin(heading)], axis=-1)


def fly(position: np.ndarray, heading, speed: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Position after a step at ``heading`` and the velocity held during it: ``(p + V dt c, V c)``."""
    c = heading_vector(heading)
    return position + (speed * dt) * c, speed * c


def limit_heading(previous: float, commanded: float, turn_limit: float) -> tuple[float, bool]:
    """The heading a UAV flies when told ``commanded``: the command itself if within
    ``turn_limit`` of ``previous`` (wrapped difference), else ``previous +- turn_limit``.

    Returns ``(heading, clamped)``. A command within the limit passes through unchanged
    (no re-wrapping), so a controller that respects the limit is obeyed exactly. "Within"
    allows ``LIMIT_TOLERANCE`` (1e-12 rad) over C: a controller's turn of exactly C can
    come back a few ulps larger from the wrap and the quaternion round trip of headings,
    and must not count as a clamped command.
    """
    delta = _wrap(float(commanded) - float(previous))
    if abs(delta) <= turn_limit + LIMIT_TOLERANCE:
        return float(commanded), False
    return _wrap(float(previous) + math.copysign(turn_limit, delta)), True


def limit_headings(previous: np.ndarray, commanded: np.ndarray, turn_limit: float) -> tuple[np.ndarray, np.ndarray]:
    """``limit_heading`` element-wise: the flown headings and where they were clamped (numpy's
    ``mod`` is Python's float ``%``, so each entry equals ``limit_heading``'s)."""
    previous = np.asarray(previous, dtype=float)
    commanded = np.asarray(commanded, dtype=float)
    delta = np.mod(commanded - previous + math.pi, _TWO_PI) - math.pi
    clamped = ~(np.abs(delta) <= turn_limit + LIMIT_TOLERANCE)
    wrapped = np.mod(previous + np.copysign(turn_limit, delta) + math.pi, _TWO_PI) - math.pi
    return np.where(clamped, wrapped, commanded), clamped


_TWO_PI = 2.0 * math.pi
#: Rounding allowance of the turn limit [rad] (see ``limit_heading``).
LIMIT_TOLERANCE = 1e-12


def _wrap(angle: float) -> float:
    """``wrap_angle`` for one float (Python's float ``%`` is numpy's ``mod``: floored, same result)."""
    return (angle + math.pi) % _TWO_PI - math.pi


def candidate_receivers(previous_positions: np.ndarray, headings: np.ndarray, speed: float, dt: float):
    """Receiver positions and velocities after flying ``headings`` (shape (..., N)) from
    ``previous_positions`` (N, 2), plus their derivatives with respect to each heading."""
    c = heading_vector(headings)
    c_perp = np.stack([-c[..., 1], c[..., 0]], axis=-1)   # d c / d psi
    positions = previous_positions + (speed * dt) * c
    velocities = speed * c
    return positions, velocities, (speed * dt) * c_perp, speed * c_perp
