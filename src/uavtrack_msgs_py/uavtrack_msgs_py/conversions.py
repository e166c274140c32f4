"""Conversions between the core's numbers and the standard messages of the graph.

Field mapping (all SI, frame ``map`` = ENU with the base station at the origin):

* ``/target/truth`` and ``/target/estimate`` (nav_msgs/Odometry): pose.position.(x, y)
  = target position; orientation identity, so child frame ``target`` is aligned
  with ``map`` and twist.linear.(x, y) is the map-frame velocity. The estimate's
  pose.covariance[0:2, 0:2] and twist.covariance[0:2, 0:2] hold the position and
  velocity blocks of P (the other rows are 0: a planar estimate); the full 4x4 P,
  with the position-velocity cross terms, is in /diagnostics (key ``state_covariance``).
* ``/uavN/odom`` (nav_msgs/Odometry): pose = UAV position and yaw (quaternion);
  child frame ``uavN/base_link``; twist in that body frame: linear.x = V.
* ``/uavN/measurement`` (geometry_msgs/Vector3Stamped): vector.x = tau (bistatic
  range sum, m), vector.y = f (bistatic range rate, m/s), vector.z = 0; frame
  ``uavN/base_link`` (the receiver). The receiver's state at measurement time is
  ``/uavN/odom`` with the same stamp.
* ``/uavN/cmd_heading`` (geometry_msgs/QuaternionStamped): commanded yaw in ``map``;
  the stamp is the step the command is for.

The nodes publish the ``*_cdr`` forms (serialized, see ``cdr``); the ``*_message`` forms are the same
bytes read back as message objects, for tools and tests.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from uavtrack_core.angles import quaternion_to_yaw, yaw_to_quaternion

from . import topics
from .cdr import CdrReader, CdrWriter
from .stamps import nanoseconds_step, stamp_step, step_nanoseconds

_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def clock_cdr(step: int, dt: float) -> bytes:
    """rosgraph_msgs/Clock of step k, serialized."""
    w = CdrWriter()
    w.stamp(step_nanoseconds(step, dt))
    return bytes(w)


def clock_message(step: int, dt: float) -> Clock:
    return deserialize_message(clock_cdr(step, dt), Clock)


_ZERO_COVARIANCE = (0.0,) * 36


def _odometry_cdr(step: int, dt: float, child_frame: str, x: float, y: float, orientation, pose_covariance,
                  vx: float, vy: float, twist_covariance) -> bytes:
    """nav_msgs/Odometry in ``map``, serialized: planar position, ``orientation`` (x, y, z, w), twist.linear
    (vx, vy), the two 6x6 covariances row-major."""
    w = CdrWriter()
    w.header(step_nanoseconds(step, dt), topics.MAP_FRAME)
    w.string(child_frame)
    w.float64s(x, y, 0.0, *orientation, *pose_covariance)
    w.float64s(vx, vy, 0.0, 0.0, 0.0, 0.0, *twist_covariance)
    return bytes(w)


def _point_state(msg: Odometry) -> np.ndarray:
    return np.array([msg.pose.pose.position.x, msg.pose.pose.position.y,
                     msg.twist.twist.linear.x, msg.twist.twist.linear.y])


def truth_cdr(state, step: int, dt: float) -> bytes:
    """Target truth ``[x, y, vx, vy]`` at step k, serialized nav_msgs/Odometry."""
    x, y, vx, vy = (float(v) for v in state[:4])
    return _odometry_cdr(step, dt, topics.TARGET_FRAME, x, y, _IDENTITY, _ZERO_COVARIANCE, vx, vy, _ZERO_COVARIANCE)


def truth_message(state, step: int, dt: float) -> Odometry:
    return deserialize_message(truth_cdr(state, step, dt), Odometry)


def truth_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, int]:
    """(state, step) of a truth message."""
    return _point_state(msg), stamp_step(msg.header.stamp, dt)


def truth_from_cdr(data: bytes, dt: float) -> tuple[np.ndarray, int]:
    """``truth_from_message`` of the serialized message (raises ``cdr.CdrError`` if it is not one)."""
    r = CdrReader(data)
    stamp, _frame = r.header()
    r.string()                               # child_frame_id
    values = r.float64s(45)                  # pose (position, orientation), its covariance, twist.linear x, y
    return np.array([values[0], values[1], values[43], values[44]]), nanoseconds_step(stamp, dt)


def estimate_cdr(state, covariance, step: int, dt: float) -> bytes:
    """The estimate, serialized nav_msgs/Odometry: P's position block in pose.covariance[0:2, 0:2], its
    velocity block in twist.covariance[0:2, 0:2], the rest 0."""
    x, y, vx, vy = (float(v) for v in state[:4])
    p = np.asarray(covariance, dtype=float).tolist()
    pose = (p[0][0], p[0][1], 0.0, 0.0, 0.0, 0.0, p[1][0], p[1][1]) + _ZERO_COVARIANCE[:28]
    twist = (p[2][2], p[2][3], 0.0, 0.0, 0.0, 0.0, p[3][2], p[3][3]) + _ZERO_COVARIANCE[:28]
    return _odometry_cdr(step, dt, topics.TARGET_FRAME, x, y, _IDENTITY, pose, vx, vy, twist)


def estimate_message(state, covariance, step: int, dt: float) -> Odometry:
    return deserialize_message(estimate_cdr(state, covariance, step, dt), Odometry)


def estimate_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(state, block-diagonal P from the message's blocks, step)."""
    cov = np.zeros((4, 4))
    cov[:2, :2] = np.asarray(msg.pose.covariance).reshape(6, 6)[:2, :2]
    cov[2:4, 2:4] = np.asarray(msg.twist.covariance).reshape(6, 6)[:2, :2]
    return _point_state(msg), cov, stamp_step(msg.header.stamp, dt)


def estimate_from_cdr(data: bytes, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
    """``estimate_from_message`` of the serialized message (raises ``cdr.CdrError`` if it is not one)."""
    r = CdrReader(data)
    stamp, _frame = r.header()
    r.string()                               # child_frame_id
    v = r.float64s(85)                       # pose (7), its covariance (36), twist (6), its covariance (36)
    cov = np.zeros((4, 4))
    cov[:2, :2] = ((v[7], v[8]), (v[13], v[14]))
    cov[2:4, 2:4] = ((v[49], v[50]), (v[55], v[56]))
    return np.array([v[0], v[1], v[43], v[44]]), cov, nanoseconds_step(stamp, dt)


def uav_odometry_cdr(index: int, position, heading: float, speed: float, step: int, dt: float) -> bytes:
    """UAV ``index``'s state after step k, serialized nav_msgs/Odometry (REP-105: twist in the body frame)."""
    return _odometry_cdr(step, dt, topics.uav_frame(index), float(position[0]), float(position[1]),
                         yaw_to_quaternion(heading), _ZERO_COVARIANCE, float(speed), 0.0, _ZERO_COVARIANCE)


def uav_odometry_message(index: int, position, heading: float, speed: float, step: int, dt: float) -> Odometry:
    return deserialize_message(uav_odometry_cdr(index, position, heading, speed, step, dt), Odometry)


def uav_state_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, float, int]:
    """(position (2,), heading, step) of a UAV odometry message."""
    q = msg.pose.pose.orientation
    return (np.array([msg.pose.pose.position.x, msg.pose.pose.position.y]),
            quaternion_to_yaw(q.x, q.y, q.z, q.w), stamp_step(msg.header.stamp, dt))


def uav_state_from_cdr(data: bytes, dt: float) -> tuple[np.ndarray, float, int]:
    """``uav_state_from_message`` of the serialized message (raises ``cdr.CdrError`` if it is not one)."""
    r = CdrReader(data)
    stamp, _frame = r.header()
    r.string()                               # child_frame_id
    x, y, _z, qx, qy, qz, qw = r.float64s(7)
    return np.array([x, y]), quaternion_to_yaw(qx, qy, qz, qw), nanoseconds_step(stamp, dt)


def measurement_cdr(index: int, tau: float, doppler: float, step: int, dt: float) -> bytes:
    """Serialized geometry_msgs/Vector3Stamped: (tau, f, 0) in UAV ``index``'s frame."""
    w = CdrWriter()
    w.header(step_nanoseconds(step, dt), topics.uav_frame(index))
    w.float64s(float(tau), float(doppler), 0.0)
    return bytes(w)


def measurement_message(index: int, tau: float, doppler: float, step: int, dt: float) -> Vector3Stamped:
    return deserialize_message(measurement_cdr(index, tau, doppler, step, dt), Vector3Stamped)


def measurement_from_message(msg: Vector3Stamped, dt: float) -> tuple[float, float, int, str]:
    """(tau, f, step, frame_id)."""
    return msg.vector.x, msg.vector.y, stamp_step(msg.header.stamp, dt), msg.header.frame_id


def measurement_from_cdr(data: bytes, dt: float) -> tuple[float, float, int, str]:
    """``measurement_from_message`` of the serialized message (raises ``cdr.CdrError`` if it is not one)."""
    r = CdrReader(data)
    stamp, frame = r.header()
    tau, doppler, _z = r.float64s(3)
    return tau, doppler, nanoseconds_step(stamp, dt), frame


def command_cdr(heading: float, step: int, dt: float) -> bytes:
    """Serialized geometry_msgs/QuaternionStamped: yaw ``heading`` in ``map``, stamped with its step."""
    w = CdrWriter()
    w.header(step_nanoseconds(step, dt), topics.MAP_FRAME)
    w.float64s(*yaw_to_quaternion(heading))
    return bytes(w)


def command_message(heading: float, step: int, dt: float) -> QuaternionStamped:
    return deserialize_message(command_cdr(heading, step, dt), QuaternionStamped)


def _commanded_heading(x: float, y: float, z: float, w: float) -> float:
    """The yaw of a command's quaternion; NaN if it is not finite or not a rotation (norm about 0)."""
    if not all(math.isfinite(v) for v in (x, y, z, w)) or (x * x + y * y + z * z + w * w) < 1e-12:
        return float("nan")
    return quaternion_to_yaw(x, y, z, w)


def command_from_message(msg: QuaternionStamped, dt: float) -> tuple[float, int]:
    """(heading, step); the heading is NaN if the quaternion is not finite or not a yaw."""
    q = msg.quaternion
    return _commanded_heading(q.x, q.y, q.z, q.w), stamp_step(msg.header.stamp, dt)


def command_from_cdr(data: bytes, dt: float) -> tuple[float, int]:
    """``command_from_message`` of the serialized message (raises ``cdr.CdrError`` if it is not one)."""
    r = CdrReader(data)
    stamp, _frame = r.header()
    return _commanded_heading(*r.float64s(4)), nanoseconds_step(stamp, dt)
