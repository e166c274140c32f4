"""/visualization markers (visualization_msgs/MarkerArray) for RViz or Foxglove.

Namespaces: ``target`` (truth, from the sim), ``estimate`` (sphere) and
``estimate_covariance`` (the 2-sigma position ellipse as a flat cylinder, from the
base), ``uavs`` (one arrow per UAV along its heading, from the base).

Many targets (marker id = the target's or the track's id): ``targets`` (a sphere per true target) and
``target_ids`` (its id as text), from the sim; ``tracks`` (each track's 2-sigma position ellipse as a
LINE_STRIP; confirmed blue, tentative grey) and ``track_ids`` (its id as text), from the base, with
``uavs``. A target gone or a track deleted since the last array is removed (action DELETE).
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
            orientation=_IDENTITY, scale=(1.0, 1.0, 1.0), points=(), text: str = "", action: int = Marker.ADD) -> None:
    """One visualization_msgs/Marker (action ADD unless given, in ``map``, at (x, y, 0), lasting for ever) onto
    ``w``; ``points`` (x, y) pairs at z = 0; every other field empty."""
    w.header(stamp_ns, topics.MAP_FRAME)
    w.string(ns)
    w.int32(ident)
    w.int32(kind)
    w.int32(action)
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
    w.string(text)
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


ELLIPSE_POINTS = 33


def ellipse_points(center, position_covariance, sigmas: float = SIGMAS) -> np.ndarray:
    """(ELLIPSE_POINTS, 2) closed polygon of the ``sigmas`` ellipse ``(p - c)^T P^-1 (p - c) = sigmas^2``."""
    values, vectors = np.linalg.eigh(0.5 * (position_covariance + position_covariance.T))
    angles = np.linspace(0.0, 2.0 * np.pi, ELLIPSE_POINTS)
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=-1) * (sigmas * np.sqrt(np.clip(values, 0.0, None)))
    return np.asarray(center, dtype=float)[:2] + unit @ vectors.T


def _removed(w: CdrWriter, stamp: int, namespaces, ids) -> None:
    for ident in ids:
        for ns in namespaces:
            _marker(w, stamp, ns, int(ident), Marker.SPHERE, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, action=Marker.DELETE)


def targets_markers_cdr(ids, states, gone, step: int, dt: float) -> bytes:
    """Serialized MarkerArray: a sphere and an id per present target; DELETE for the ids ``gone``."""
    stamp = step_nanoseconds(step, dt)
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    w = CdrWriter()
    w.uint32(2 * len(states) + 2 * len(gone))
    for ident, (x, y) in zip(np.asarray(ids).tolist(), states[:, :2].tolist()):
        _marker(w, stamp, "targets", ident, Marker.SPHERE, (1.0, 0.2, 0.2, 1.0), x, y, scale=(60.0, 60.0, 60.0))
        _marker(w, stamp, "target_ids", ident, Marker.TEXT_VIEW_FACING, (1.0, 0.2, 0.2, 1.0), x, y + 80.0,
                scale=(1.0, 1.0, 60.0), text=f"target {ident}")
    _removed(w, stamp, ("targets", "target_ids"), gone)
    return bytes(w)


def tracks_markers_cdr(tracks, positions, headings, step: int, dt: float, deleted=None) -> bytes:
    """Serialized MarkerArray: per track (``StepTracks``-like) its ellipse and id, DELETE for the ids
    ``deleted`` (default: the tracks' own ``deleted``); the UAVs' heading arrows as ``base_markers_cdr``'s."""
    stamp = step_nanoseconds(step, dt)
    positions = np.asarray(positions, dtype=float)
    headings = np.asarray(headings, dtype=float)
    ends = positions + 150.0 * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    deleted = tuple(getattr(tracks, "deleted", ()) if deleted is None else deleted)
    w = CdrWriter()
    w.uint32(2 * len(tracks.ids) + 2 * len(deleted) + len(positions))
    for ident, state, cov, confirmed in zip(np.asarray(tracks.ids).tolist(), tracks.states, tracks.covariances,
                                            np.asarray(tracks.confirmed).tolist()):
        rgba = (0.2, 0.4, 1.0, 1.0) if confirmed else (0.6, 0.6, 0.6, 0.8)
        points = ellipse_points(state, np.asarray(cov)[:2, :2]).tolist()
        _marker(w, stamp, "tracks", ident, Marker.LINE_STRIP, rgba, 0.0, 0.0, scale=(8.0, 1.0, 1.0), points=points)
        _marker(w, stamp, "track_ids", ident, Marker.TEXT_VIEW_FACING, rgba, float(state[0]), float(state[1]) - 80.0,
                scale=(1.0, 1.0, 60.0), text=f"track {ident}" + ("" if confirmed else "?"))
    _removed(w, stamp, ("tracks", "track_ids"), deleted)
    for i, (start, end) in enumerate(zip(positions.tolist(), ends.tolist())):
        _marker(w, stamp, "uavs", i, Marker.ARROW, (0.1, 0.8, 0.2, 1.0), 0.0, 0.0, scale=(20.0, 40.0, 40.0),
                points=(start, end))
    return bytes(w)
