"""The serialized messages the nodes publish are rclpy's serialization of the same message built field
by field (the reference builders below use the message definitions' own field names): the same length,
and read back by rclpy, the same message as rclpy's own bytes read back (compared by ``repr``: every field, NaN too).
Not compared byte for byte: rclpy leaves the alignment padding uninitialised (seen: ``f0 27 10 b4``
between a frame id and the next double)."""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, QuaternionStamped, Vector3Stamped
from hypothesis import example, given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import Marker, MarkerArray

from uavtrack_core.angles import yaw_to_quaternion
from uavtrack_msgs_py import conversions, diagnostics, markers, topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.stamps import step_stamp

finite = st.floats(min_value=-1e7, max_value=1e7, allow_nan=False, allow_infinity=False)
values = st.floats(allow_nan=True, allow_infinity=True)      # what a faulty node could publish
steps = st.integers(min_value=0, max_value=10**7)
dts = st.sampled_from([1.0, 0.1, 0.05, 2.5, 1e-3])
angles = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
# ROS strings are C strings of UTF-8
texts = st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)), max_size=12)


def same(data: bytes, expected) -> bool:
    """``data`` is ``expected`` serialized."""
    reference = serialize_message(expected)
    return (len(data) == len(reference)
            and repr(deserialize_message(data, type(expected))) == repr(deserialize_message(reference, type(expected))))


def odometry(step, dt, child, x, y, q, pose_cov, vx, vy, twist_cov) -> Odometry:
    msg = Odometry()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.MAP_FRAME
    msg.child_frame_id = child
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    msg.pose.covariance = [float(v) for v in pose_cov]
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = vx, vy
    msg.twist.covariance = [float(v) for v in twist_cov]
    return msg


def marker(step, dt, ns, ident, kind, rgba, x, y, q=(0.0, 0.0, 0.0, 1.0), scale=(1.0, 1.0, 1.0), points=()):
    m = Marker()
    m.header.stamp = step_stamp(step, dt)
    m.header.frame_id = topics.MAP_FRAME
    m.ns, m.id, m.type, m.action = ns, ident, kind, Marker.ADD
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    m.pose.position.x, m.pose.position.y = x, y
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
    m.scale.x, m.scale.y, m.scale.z = scale
    m.points = [Point(x=px, y=py, z=0.0) for px, py in points]
    return m


@given(steps, dts)
def test_clock(step, dt):
    assert same(conversions.clock_cdr(step, dt), Clock(clock=step_stamp(step, dt)))


@given(st.lists(values, min_size=4, max_size=4), steps, dts)
def test_truth(state, step, dt):
    zero = [0.0] * 36
    expected = odometry(step, dt, topics.TARGET_FRAME, state[0], state[1], (0.0, 0.0, 0.0, 1.0), zero,
                        state[2], state[3], zero)
    assert same(conversions.truth_cdr(np.array(state), step, dt), expected)


@given(st.lists(finite, min_size=4, max_size=4), st.lists(finite, min_size=16, max_size=16), steps, dts)
def test_estimate(state, cov, step, dt):
    p = np.array(cov).reshape(4, 4)
    pose, twist = np.zeros((6, 6)), np.zeros((6, 6))
    pose[:2, :2], twist[:2, :2] = p[:2, :2], p[2:, 2:]
    expected = odometry(step, dt, topics.TARGET_FRAME, state[0], state[1], (0.0, 0.0, 0.0, 1.0), pose.ravel(),
                        state[2], state[3], twist.ravel())
    assert same(conversions.estimate_cdr(np.array(state), p, step, dt), expected)


@given(st.integers(0, 200), finite, finite, angles, finite, steps, dts)
def test_uav_odometry(index, x, y, heading, speed, step, dt):
    zero = [0.0] * 36
    expected = odometry(step, dt, topics.uav_frame(index), x, y, yaw_to_quaternion(heading), zero, speed, 0.0, zero)
    assert same(conversions.uav_odometry_cdr(index, np.array([x, y]), heading, speed, step, dt), expected)


@given(st.integers(0, 200), values, values, steps, dts)
def test_measurement(index, tau, doppler, step, dt):
    msg = Vector3Stamped()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.uav_frame(index)
    msg.vector.x, msg.vector.y = tau, doppler
    assert same(conversions.measurement_cdr(index, tau, doppler, step, dt), msg)


@given(angles, steps, dts)
@example(math.nan, 3, 1.0)
def test_command(heading, step, dt):
    msg = QuaternionStamped()
    msg.header.stamp = step_stamp(step, dt)
    msg.header.frame_id = topics.MAP_FRAME
    msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w = yaw_to_quaternion(heading)
    assert same(conversions.command_cdr(heading, step, dt), msg)


@given(st.lists(st.tuples(st.sampled_from([0, 1, 2, 3]), texts, texts, texts,
                          st.dictionaries(texts, st.one_of(texts, finite, st.integers()), max_size=5)),
                max_size=6), steps, dts)
def test_diagnostics(statuses, step, dt):
    expected = DiagnosticArray()
    expected.header.stamp = step_stamp(step, dt)
    built = []
    for level, name, message, hardware_id, pairs in statuses:
        built.append(diagnostics.status(name, level, message, pairs, hardware_id))
        expected.status.append(DiagnosticStatus(
            level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
            values=[KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v)) for k, v in pairs.items()]))
    assert same(diagnostics.diagnostics_cdr(step, dt, built), expected)


few_names = st.sampled_from(["a", "b", "base_station: filter", "é"])      # repeated names and keys


@given(st.lists(st.tuples(st.sampled_from([0, 1, 2, 3]), few_names, texts, texts,
                          st.lists(st.tuples(few_names, texts), max_size=4)), max_size=6), steps, dts,
       st.integers(0, 10**6))
def test_a_diagnostics_report_reads_the_bytes_as_the_message(statuses, step, dt, cut):
    """``report_from_cdr`` of rclpy's bytes equals ``report_from_message`` (first status of a name, last
    value of a key); cut bytes raise CdrError rather than give a partial report."""
    msg = DiagnosticArray()
    msg.header.stamp = step_stamp(step, dt)
    msg.status = [DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hardware_id,
                                   values=[KeyValue(key=k, value=v) for k, v in pairs])
                  for level, name, message, hardware_id, pairs in statuses]
    data = serialize_message(msg)
    report = diagnostics.report_from_cdr(data)
    assert report == diagnostics.report_from_message(msg)
    assert report.step(dt) == step
    for st_ in msg.status:
        assert report.values[st_.name] == diagnostics.status_values(msg, st_.name)
        assert report.levels[st_.name] == diagnostics.status_level(msg, st_.name)
    try:                               # no partial report: an error, or a cut of trailing padding alone
        partial = diagnostics.report_from_cdr(data[:cut % len(data)])
    except CdrError:
        pass
    else:
        assert partial == report and not any(data[cut % len(data):])


@given(st.lists(finite, min_size=4, max_size=4), steps, dts)
def test_target_markers(state, step, dt):
    expected = MarkerArray(markers=[marker(step, dt, "target", 0, Marker.SPHERE, (1.0, 0.2, 0.2, 1.0),
                                           state[0], state[1], scale=(60.0, 60.0, 60.0))])
    assert same(markers.target_markers_cdr(np.array(state), step, dt), expected)


@given(st.integers(0, 40), st.lists(finite, min_size=4, max_size=4), st.integers(0, 2**32 - 1), steps, dts)
def test_base_markers(n, state, seed, step, dt):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(4, 4)) * rng.uniform(0.1, 1e3)
    cov = a @ a.T
    positions = rng.uniform(-1e4, 1e4, size=(n, 2))
    headings = rng.uniform(-4.0, 4.0, size=n)
    major, minor, yaw = markers.covariance_ellipse(cov[:2, :2])
    expected = [marker(step, dt, "estimate", 0, Marker.SPHERE, (0.2, 0.4, 1.0, 1.0), state[0], state[1],
                       scale=(50.0, 50.0, 50.0)),
                marker(step, dt, "estimate_covariance", 0, Marker.CYLINDER, (0.2, 0.4, 1.0, 0.3), state[0], state[1],
                       q=yaw_to_quaternion(yaw), scale=(max(major, 1.0), max(minor, 1.0), 1.0))]
    ends = positions + 150.0 * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    for i in range(n):
        expected.append(marker(step, dt, "uavs", i, Marker.ARROW, (0.1, 0.8, 0.2, 1.0), 0.0, 0.0,
                               scale=(20.0, 40.0, 40.0), points=[tuple(positions[i]), tuple(ends[i])]))
    got = markers.base_markers_cdr(np.array(state), cov, positions, headings, step, dt)
    assert same(got, MarkerArray(markers=expected))


@given(st.integers(0, 200), values, values, angles, steps, dts)
def test_the_base_reads_the_serialized_messages_as_the_message_objects(index, x, y, heading, step, dt):
    odometry = conversions.uav_odometry_message(index, np.array([x, y]), heading, 30.0, step, dt)
    position, yaw, k = conversions.uav_state_from_cdr(serialize_message(odometry), dt)
    expected = conversions.uav_state_from_message(odometry, dt)
    assert repr((position.tolist(), yaw, k)) == repr((expected[0].tolist(), *expected[1:]))
    measurement = conversions.measurement_message(index, x, y, step, dt)
    assert repr(conversions.measurement_from_cdr(serialize_message(measurement), dt)) == \
        repr(conversions.measurement_from_message(measurement, dt))
    truth = conversions.truth_message(np.array([x, y, y, x]), step, dt)
    state, k = conversions.truth_from_cdr(serialize_message(truth), dt)
    expected = conversions.truth_from_message(truth, dt)
    assert repr((state.tolist(), k)) == repr((expected[0].tolist(), expected[1]))
    estimate = conversions.estimate_message(np.array([x, y, y, x]), np.arange(16.0).reshape(4, 4) * x, step, dt)
    state, cov, k = conversions.estimate_from_cdr(serialize_message(estimate), dt)
    expected = conversions.estimate_from_message(estimate, dt)
    assert repr((state.tolist(), cov.tolist(), k)) == repr((expected[0].tolist(), expected[1].tolist(), expected[2]))
    command = conversions.command_message(heading, step, dt)
    assert repr(conversions.command_from_cdr(serialize_message(command), dt)) == \
        repr(conversions.command_from_message(command, dt))


def test_bytes_that_are_not_a_message_raise_a_cdr_error():
    import pytest

    from uavtrack_msgs_py.cdr import CdrError

    good = conversions.measurement_cdr(0, 1.0, 2.0, 3, 1.0)
    # bytes 4-12 stamp, 12-16 the frame id's length, 16-31 the frame id, 36-60 the three doubles
    assert conversions.measurement_from_cdr(good, 1.0) == (1.0, 2.0, 3, topics.uav_frame(0))
    for data, words in ((b"", "encapsulation missing"), (b"\x07\x07abcd", "encapsulation 0707"),
                        (good[:-1], "ends at byte"), (good[:10], "ends at byte"),
                        (good[:12] + b"\xff\xff\xff\x7f" + good[16:], "bad string"),
                        (good[:16] + b"\xff" * 14 + b"\x00" + good[31:], "not UTF-8")):
        with pytest.raises(CdrError, match=words):
            conversions.measurement_from_cdr(data, 1.0)
    # the other byte order, as a big-endian host would send it
    flipped = b"\x00\x00\x00\x00" + b"".join(good[i:i + 4][::-1] for i in (4, 8, 12)) + good[16:36]
    flipped += b"".join(good[i:i + 8][::-1] for i in (36, 44, 52))
    assert conversions.measurement_from_cdr(flipped, 1.0) == (1.0, 2.0, 3, topics.uav_frame(0))
