"""/visualization markers (visualization_msgs/MarkerArray) for RViz or Foxglove.

Namespaces: ``target`` (truth, from the sim), ``estimate`` (sphere) and
``estimate_covariance`` (the 2-sigma position ellipse as a flat cylinder, from the
base), ``uavs`` (one arrow per UAV along its heading, from the base).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker, MarkerArray

from uavtrack_core.angles import yaw_to_quaternion

from . import topics
from .stamps import step_stamp

SIGMAS = 2.0


def _marker(ns: str, ident: int, kind: int, step: int, dt: float, rgba) -> Marker:
    m = Marker()
    m.header.stamp = step_stamp(step, dt)
    m.header.frame_id = topics.MAP_FRAME
    m.ns, m.id, m.type, m.action = ns, ident, kind, Marker.ADD
    m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in rgba)
    m.pose.orientation.w = 1.0
    return m


def target_markers(state, step: int, dt: float) -> MarkerArray:
    m = _marker("target", 0, Marker.SPHERE, step, dt, (1.0, 0.2, 0.2, 1.0))
    m.pose.position.x, m.pose.position.y = float(state[0]), float(state[1])
    m.scale.x = m.scale.y = m.scale.z = 60.0
    return MarkerArray(markers=[m])


def covariance_ellipse(position_covariance: np.ndarray, sigmas: float = SIGMAS) -> tuple[float, float, float]:
    """(major diameter, minor diameter, yaw of the major axis) of the ``sigmas`` ellipse of a 2x2 covariance."""
    values, vectors = np.linalg.eigh(0.5 * (position_covariance + position_covariance.T))
    values = np.clip(values, 0.0, None)
    major = vectors[:, 1]
    return (2 * sigmas * float(np.sqrt(values[1])), 2 * sigmas * float(np.sqrt(values[0])),
            float(np.arctan2(major[1], major[0])))


def base_markers(state, covariance, positions, headings, step: int, dt: float) -> MarkerArray:
    """Estimate, its covariance ellipse, and the UAVs with heading arrows."""
    est = _marker("estimate", 0, Marker.SPHERE, step, dt, (0.2, 0.4, 1.0, 1.0))
    est.pose.position.x, est.pose.position.y = float(state[0]), float(state[1])
    est.scale.x = est.scale.y = est.scale.z = 50.0
    ell = _marker("estimate_covariance", 0, Marker.CYLINDER, step, dt, (0.2, 0.4, 1.0, 0.3))
    ell.pose.position.x, ell.pose.position.y = float(state[0]), float(state[1])
    major, minor, yaw = covariance_ellipse(np.asarray(covariance)[:2, :2])
    q = ell.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(yaw)
    ell.scale.x, ell.scale.y, ell.scale.z = max(major, 1.0), max(minor, 1.0), 1.0
    markers = [est, ell]
    for i, (p, h) in enumerate(zip(positions, headings)):
        arrow = _marker("uavs", i, Marker.ARROW, step, dt, (0.1, 0.8, 0.2, 1.0))
        start = Point(x=float(p[0]), y=float(p[1]), z=0.0)
        end = Point(x=float(p[0] + 150.0 * np.cos(h)), y=float(p[1] + 150.0 * np.sin(h)), z=0.0)
        arrow.points = [start, end]
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 20.0, 40.0, 40.0
        arrow.pose.orientation.w = 1.0
        markers.append(arrow)
    return MarkerArray(markers=markers)
