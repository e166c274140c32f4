"""/visualization markers (visualization_msgs/MarkerArray) for RViz or Foxglove.

Namespaces: ``target`` (truth, from the sim), ``estimate`` (sphere) and
``estimate_covariance`` (the 2-sigma position ellipse as a flat cylinder, from the
base), ``uavs`` (one arrow per UAV along its heading, from the base).
"""

from __future__ import annotations

import numpy as np
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from uavtrack_core.angles import yaw_to_quaternion

from . import topics
from .cdr import CdrWriter
from .stamps import step_nanoseconds

SIGMAS = 2.0
_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _marker(w: CdrWriter, stamp_ns: int, ns: str, ident: int, kind: int, rgba, x: float, y: float,
            orientation=_IDENTITY, scale=(1.0, 1.0, 1.0), points=()) -> None:
    """One visualization_msgs/Marker (action ADD, in ``map``, at (x, y, 0), lasting for ever) onto ``w``;
    ``points`` (x, y) pairs at z = 0; every other field empty."""
    w.header(stamp_ns, topics.MAP_FRAME)
    w.string(ns)
    w.int32(ident)
    w.int32(kind)
    w.int32(Marker.ADD)
    w.float64s(x, y, 0.0, *orientation, *scale)
    w.float32s(*rgba)
    w.time(0, 0)                 # lifetime
    w.octet(0)                   # frame_locked
    w.uint32(len(points))
    for px, py in points:
        w.float64s(px, py, 0.0)
    w.uint32(0)                  # colors
    w.string("")                 # texture_resource
    w.header(0, "")              # texture: sensor_msgs/CompressedImage
    w.string("")
    w.uint32(0)
    w.uint32(0)                  # uv_coordinates
    w.string("")                 # text
    w.string("")                 # mesh_resource
    w.string("")                 # mesh_file: filename, data
    w.uint32(0)
    w.octet(0)                   # mesh_use_embedded_materials


def target_markers_cdr(state, step: int, dt: float) -> bytes:
    """Serialized MarkerArray: the target truth as a sphere."""
    w = CdrWriter()
    w.uint32(1)
    _marker(w, step_nanoseconds(step, dt), "target", 0, Marker.SPHERE, (1.0, 0.2, 0.2, 1.0),
            float(state[0]), float(state[1]), scale=(60.0, 60.0, 60.0))
    return bytes(w)


def target_markers(state, step: int, dt: float) -> MarkerArray:
    return deserialize_message(target_markers_cdr(state, step, dt), MarkerArray)


def covariance_ellipse(position_covariance: np.ndarray, sigmas: float = SIGMAS) -> tuple[float, float, float]:
    """(major diameter, minor diameter, yaw of the major axis) of the ``sigmas`` ellipse of a 2x2 covariance."""
    values, vectors = np.linalg.eigh(0.5 * (position_covariance + position_covariance.T))
    values = np.clip(values, 0.0, None)
    major = vectors[:, 1]
    return (2 * sigmas * float(np.sqrt(values[1])), 2 * sigmas * float(np.sqrt(values[0])),
            float(np.arctan2(major[1], major[0])))


def base_markers_cdr(state, covariance, positions, headings, step: int, dt: float) -> bytes:
    """Serialized MarkerArray: the estimate, its covariance ellipse, and the UAVs with 150 m heading arrows."""
    stamp = step_nanoseconds(step, dt)
    x, y = float(state[0]), float(state[1])
    major, minor, yaw = covariance_ellipse(np.asarray(covariance)[:2, :2])
    positions = np.asarray(positions, dtype=float)
    headings = np.asarray(headings, dtype=float)
    ends = positions + 150.0 * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    w = CdrWriter()
    w.uint32(2 + len(positions))
    _marker(w, stamp, "estimate", 0, Marker.SPHERE, (0.2, 0.4, 1.0, 1.0), x, y, scale=(50.0, 50.0, 50.0))
    _marker(w, stamp, "estimate_covariance", 0, Marker.CYLINDER, (0.2, 0.4, 1.0, 0.3), x, y,
            orientation=yaw_to_quaternion(yaw), scale=(max(major, 1.0), max(minor, 1.0), 1.0))
    for i, (start, end) in enumerate(zip(positions.tolist(), ends.tolist())):
        _marker(w, stamp, "uavs", i, Marker.ARROW, (0.1, 0.8, 0.2, 1.0), 0.0, 0.0, scale=(20.0, 40.0, 40.0),
                points=(start, end))
    return bytes(w)


def base_markers(state, covariance, positions, headings, step: int, dt: float) -> MarkerArray:
    return deserialize_message(base_markers_cdr(state, covariance, positions, headings, step, dt), MarkerArray)
