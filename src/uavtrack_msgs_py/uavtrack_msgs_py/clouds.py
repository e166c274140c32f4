"""The many-targets graph's lists as sensor_msgs/PointCloud2: echoes, the targets' truth, the tracks.

Why PointCloud2: each list has a variable length (a UAV's echoes of a step, the targets present, the
tracks alive); its columns are named and typed (``PointField``), so ``ros2 topic echo``, rosbag2,
Foxglove and RViz read them with no custom message package; and it has a ``std_msgs/Header``, whose
stamp is the step's time (``stamps``) as on every other topic of the graph. ``Float64MultiArray`` has
no header (no stamp, no frame) and no field names.

Every field is float64 (``PointField.FLOAT64``, count 1), little endian, packed in the order listed,
``height`` 1, ``width`` the number of rows, ``is_dense`` true: a cloud's data is the rows of one
(n, F) float64 array. Ids and flags are integers held exactly in float64.

* ``/uavN/echoes``: ``tau`` [m], ``doppler`` [m/s], one row per echo, unordered, no identity; frame
  ``uavN/base_link`` (the receiver); an empty cloud when nothing was detected.
* ``/targets/truth``: ``x, y, z, vx, vy, id`` of every present target (map frame, z = 0).
* ``/targets/tracks``: ``x, y, z, vx, vy, id, confirmed`` then the upper triangle of the 4x4
  covariance of ``[x, y, vx, vy]`` row by row (``p00 p01 p02 p03 p11 p12 p13 p22 p23 p33``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from . import topics
from .cdr import CdrError, CdrReader, CdrWriter
from .stamps import nanoseconds_step, step_nanoseconds

ECHO_FIELDS = ("tau", "doppler")
TRUTH_FIELDS = ("x", "y", "z", "vx", "vy", "id")
_UPPER = tuple((r, c) for r in range(4) for c in range(r, 4))
COVARIANCE_FIELDS = tuple(f"p{r}{c}" for r, c in _UPPER)
TRACK_FIELDS = ("x", "y", "z", "vx", "vy", "id", "confirmed") + COVARIANCE_FIELDS
_FLOAT64 = PointField.FLOAT64
_ROWS, _COLS = np.array([r for r, _ in _UPPER]), np.array([c for _, c in _UPPER])


def cloud_cdr(stamp_ns: int, frame_id: str, fields: tuple[str, ...], rows) -> bytes:
    """Serialized PointCloud2 of ``rows`` (n, len(fields)) float64, one point per row."""
    data = np.ascontiguousarray(np.asarray(rows, dtype="<f8").reshape(-1, len(fields)))
    w = CdrWriter()
    w.header(stamp_ns, frame_id)
    w.uint32(1)                               # height
    w.uint32(data.shape[0])                   # width
    w.uint32(len(fields))
    for j, name in enumerate(fields):
        w.string(name)
        w.uint32(8 * j)                       # offset
        w.octet(_FLOAT64)
        w.uint32(1)                           # count
    w.octet(0)                                # is_bigendian
    w.uint32(8 * len(fields))                 # point_step
    w.uint32(8 * len(fields) * data.shape[0])  # row_step
    w.uint32(data.nbytes)
    w.buffer += data.tobytes()
    w.octet(1)                                # is_dense
    return bytes(w)


def cloud_from_cdr(data: bytes, fields: tuple[str, ...]) -> tuple[int, str, np.ndarray]:
    """(stamp ns, frame_id, rows (n, F)) of a serialized PointCloud2 laid out as ``cloud_cdr`` writes it
    with ``fields``; ``CdrError`` for any other bytes (another layout included)."""
    r = CdrReader(data)
    stamp, frame = r.header()
    height, width, count = r.uint32(), r.uint32(), r.uint32()
    names = []
    for j in range(count):
        name, offset, kind, n = r.string(), r.uint32(), r.octet(), r.uint32()
        if (offset, kind, n) != (8 * j, _FLOAT64, 1):
            raise CdrError(f"PointCloud2 field '{name}' is not float64 number {j} (offset {offset}, type {kind})")
        names.append(name)
    if tuple(names) != fields:
        raise CdrError(f"PointCloud2 fields {names}, expected {list(fields)}")
    bigendian, point_step, _row_step, size = r.octet(), r.uint32(), r.uint32(), r.uint32()
    rows = height * width
    if bigendian or point_step != 8 * len(fields) or size != rows * point_step:
        raise CdrError(f"PointCloud2 of {rows} points of {point_step} bytes holds {size} bytes")
    end = r.offset + size
    if end > len(r.data):
        raise CdrError(f"message ends at byte {len(r.data)}, {size} bytes of points expected at {r.offset}")
    values = np.frombuffer(bytes(r.data[r.offset:end]), dtype="<f8").reshape(rows, len(fields)).astype(float)
    return stamp, frame, values


def echoes_cdr(index: int, values, step: int, dt: float) -> bytes:
    """UAV ``index``'s echoes of step k, ``values`` (E, 2) ``[tau, f]``, serialized (E = 0: an empty cloud)."""
    return cloud_cdr(step_nanoseconds(step, dt), topics.uav_frame(index), ECHO_FIELDS, values)


def echoes_from_cdr(data: bytes, dt: float) -> tuple[np.ndarray, int, str]:
    """(values (E, 2), step, frame_id) of a serialized ``/uavN/echoes``."""
    stamp, frame, values = cloud_from_cdr(data, ECHO_FIELDS)
    return values, nanoseconds_step(stamp, dt), frame


def targets_truth_cdr(ids, states, step: int, dt: float) -> bytes:
    """The present targets' ids (n,) and states (n, 4) ``[x, y, vx, vy]`` at step k, serialized."""
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    rows = np.column_stack([states[:, :2], np.zeros(len(states)), states[:, 2:], np.asarray(ids, dtype=float)])
    return cloud_cdr(step_nanoseconds(step, dt), topics.MAP_FRAME, TRUTH_FIELDS, rows)


def targets_truth_from_cdr(data: bytes, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(ids (n,), states (n, 4), step) of a serialized ``/targets/truth``."""
    stamp, _frame, rows = cloud_from_cdr(data, TRUTH_FIELDS)
    return rows[:, 5].astype(int), rows[:, [0, 1, 3, 4]], nanoseconds_step(stamp, dt)


@dataclass(frozen=True)
class Tracks:
    """The tracks of one step as ``/targets/tracks`` carries them."""

    step: int
    ids: np.ndarray          # (T,)
    states: np.ndarray       # (T, 4)
    covariances: np.ndarray  # (T, 4, 4)
    confirmed: np.ndarray    # (T,) bool


def tracks_cdr(ids, states, covariances, confirmed, step: int, dt: float) -> bytes:
    """The tracks after step k (``MultiTargetTracker``'s ``StepTracks`` fields), serialized."""
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    covs = np.asarray(covariances, dtype=float).reshape(-1, 4, 4)
    rows = np.column_stack([states[:, :2], np.zeros(len(states)), states[:, 2:], np.asarray(ids, dtype=float),
                            np.asarray(confirmed, dtype=float), covs[:, _ROWS, _COLS]])
    return cloud_cdr(step_nanoseconds(step, dt), topics.MAP_FRAME, TRACK_FIELDS, rows)


def tracks_from_cdr(data: bytes, dt: float) -> Tracks:
    """The ``Tracks`` of a serialized ``/targets/tracks`` (the covariance rebuilt symmetric)."""
    stamp, _frame, rows = cloud_from_cdr(data, TRACK_FIELDS)
    covs = np.zeros((len(rows), 4, 4))
    covs[:, _ROWS, _COLS] = rows[:, 7:]
    covs[:, _COLS, _ROWS] = rows[:, 7:]
    return Tracks(nanoseconds_step(stamp, dt), rows[:, 5].astype(int), rows[:, [0, 1, 3, 4]], covs,
                  rows[:, 6] != 0.0)


def cloud_message(data: bytes) -> PointCloud2:
    """The message object of serialized PointCloud2 bytes (tools and tests)."""
    return deserialize_message(data, PointCloud2)


def cloud_bytes(msg: PointCloud2) -> bytes:
    """A PointCloud2 message object serialized: read it with the ``*_from_cdr`` functions (a bag's or a
    monitor's message objects)."""
    return serialize_message(msg)
