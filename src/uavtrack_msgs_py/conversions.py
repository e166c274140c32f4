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
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from uavtrack_core.angles import quaternion_to_yaw, yaw_to_quaternion

from . import topics
from .stamps import stamp_step, step_stamp


def clock_message(step: int, dt: float) -> Clock:
    return Clock(clock=step_stamp(step, dt))


def _point_odometry(state, step: int, dt: float, child_frame: str) -> Odometry:
    msg = Odometry()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.MAP_FRAME
    msg.child_frame_id = child_frame
    msg.pose.pose.position.x = float(state[0])
    msg.pose.pose.position.y = float(state[1])
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = float(state[2])
    msg.twist.twist.linear.y = float(state[3])
    return msg


def _point_state(msg: Odometry) -> np.ndarray:
    return np.array([msg.pose.pose.position.x, msg.pose.pose.position.y,
                     msg.twist.twist.linear.x, msg.twist.twist.linear.y])


def truth_message(state, step: int, dt: float) -> Odometry:
    """Target truth ``[x, y, vx, vy]`` at step k."""
    return _point_odometry(state, step, dt, topics.TARGET_FRAME)


def truth_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, int]:
    """(state, step) of a truth message."""
    return _point_state(msg), stamp_step(msg.header.stamp, dt)


def estimate_message(state, covariance, step: int, dt: float) -> Odometry:
    """The estimate with P's position block in pose.covariance and velocity block in twist.covariance."""
    msg = _point_odometry(state, step, dt, topics.TARGET_FRAME)
    pose_cov = np.zeros((6, 6))
    twist_cov = np.zeros((6, 6))
    pose_cov[:2, :2] = covariance[:2, :2]
    twist_cov[:2, :2] = covariance[2:4, 2:4]
    msg.pose.covariance = pose_cov.ravel().tolist()
    msg.twist.covariance = twist_cov.ravel().tolist()
    return msg


def estimate_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(state, block-diagonal P from the message's blocks, step)."""
    cov = np.zeros((4, 4))
    cov[:2, :2] = np.asarray(msg.pose.covariance).reshape(6, 6)[:2, :2]
    cov[2:4, 2:4] = np.asarray(msg.twist.covariance).reshape(6, 6)[:2, :2]
    return _point_state(msg), cov, stamp_step(msg.header.stamp, dt)


def uav_odometry_message(index: int, position, heading: float, speed: float, step: int, dt: float) -> Odometry:
    """UAV ``index``'s state after step k (REP-105: twist in the body frame)."""
    msg = Odometry()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.MAP_FRAME
    msg.child_frame_id = topics.uav_frame(index)
    msg.pose.pose.position.x = float(position[0])
    msg.pose.pose.position.y = float(position[1])
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(heading)
    msg.twist.twist.linear.x = float(speed)
    return msg


def uav_state_from_message(msg: Odometry, dt: float) -> tuple[np.ndarray, float, int]:
    """(position (2,), heading, step) of a UAV odometry message."""
    q = msg.pose.pose.orientation
    return (np.array([msg.pose.pose.position.x, msg.pose.pose.position.y]),
            quaternion_to_yaw(q.x, q.y, q.z, q.w), stamp_step(msg.header.stamp, dt))


def measurement_message(index: int, tau: float, doppler: float, step: int, dt: float) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.uav_frame(index)
    msg.vector.x = float(tau)
    msg.vector.y = float(doppler)
    return msg


def measurement_from_message(msg: Vector3Stamped, dt: float) -> tuple[float, float, int, str]:
    """(tau, f, step, frame_id)."""
    return msg.vector.x, msg.vector.y, stamp_step(msg.header.stamp, dt), msg.header.frame_id


def command_message(heading: float, step: int, dt: float) -> QuaternionStamped:
    msg = QuaternionStamped()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.MAP_FRAME
    q = msg.quaternion
    q.x, q.y, q.z, q.w = yaw_to_quaternion(heading)
    return msg


def command_from_message(msg: QuaternionStamped, dt: float) -> tuple[float, int]:
    """(heading, step); the heading is NaN if the quaternion is not finite or not a yaw."""
    q = msg.quaternion
    values = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values) or (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) < 1e-12:
        return float("nan"), stamp_step(msg.header.stamp, dt)
    return quaternion_to_yaw(*values), stamp_step(msg.header.stamp, dt)
