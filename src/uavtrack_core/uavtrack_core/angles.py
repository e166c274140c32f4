"""Angles and planar orientations (REP-103: yaw counter-clockwise from +x, radians)."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle):
    """Wrap to [-pi, pi): ``(a + pi) mod 2pi - pi``. Works on scalars and arrays."""
    return np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Planar yaw to a unit quaternion ``(x, y, z, w) = (0, 0, sin(yaw/2), cos(yaw/2))``."""
    half = 0.5 * float(yaw)
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw of a quaternion: ``atan2(2(wz + xy), 1 - 2(y^2 + z^2))``, in [-pi, pi]."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_through_quaternion(yaw: float) -> float:
    """The yaw a receiver reads after ``yaw`` travelled as a quaternion.

    Messages carry headings as quaternions (nav_msgs/Odometry, QuaternionStamped);
    the round trip can move the value by an ulp. The offline simulation applies
    this same conversion so that it and the ROS system agree bit for bit.
    """
    return quaternion_to_yaw(*yaw_to_quaternion(yaw))
