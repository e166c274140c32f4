"""The interface contract: conversions round-trip, stamps name steps, QoS and parameters as documented."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from uavtrack_core.angles import yaw_through_quaternion
from uavtrack_msgs_py import conversions, diagnostics, markers, qos, topics
from uavtrack_msgs_py.stamps import stamp_step, step_stamp

finite = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False, allow_infinity=False)
angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)


def through_cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


@given(st.integers(min_value=0, max_value=10**6), st.sampled_from([1.0, 0.1, 0.05, 2.5]))
def test_stamps_name_their_step(step, dt):
    assert stamp_step(step_stamp(step, dt), dt) == step


@given(st.lists(finite, min_size=4, max_size=4), st.integers(0, 5000))
def test_truth_round_trip_is_exact(state, step):
    msg = through_cdr(conversions.truth_message(np.array(state), step, 1.0))
    back, k = conversions.truth_from_message(msg, 1.0)
    assert k == step and np.array_equal(back, np.array(state))
    assert msg.header.frame_id == topics.MAP_FRAME and msg.child_frame_id == topics.TARGET_FRAME


@settings(max_examples=50)
@given(st.lists(finite, min_size=4, max_size=4), st.lists(st.floats(0.1, 1e4), min_size=4, max_size=4))
def test_estimate_carries_position_and_velocity_blocks(state, variances):
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4))
    cov = a @ a.T + np.diag(variances)
    msg = through_cdr(conversions.estimate_message(np.array(state), cov, 7, 1.0))
    back, blocks, k = conversions.estimate_from_message(msg, 1.0)
    assert k == 7 and np.array_equal(back, np.array(state))
    assert np.array_equal(blocks[:2, :2], cov[:2, :2]) and np.array_equal(blocks[2:, 2:], cov[2:, 2:])


@given(finite, finite, angles, st.integers(0, 5000), st.integers(0, 7))
def test_uav_odometry_round_trip(x, y, heading, step, index):
    msg = through_cdr(conversions.uav_odometry_message(index, np.array([x, y]), heading, 10.0, step, 1.0))
    position, yaw, k = conversions.uav_state_from_message(msg, 1.0)
    assert k == step and np.array_equal(position, [x, y])
    assert yaw == yaw_through_quaternion(heading)          # the conversion the offline simulation applies
    assert abs(math.remainder(yaw - heading, 2 * math.pi)) < 1e-12
    assert msg.child_frame_id == f"uav{index + 1}/base_link" and msg.twist.twist.linear.x == 10.0


@given(finite, finite, st.integers(0, 5000))
def test_measurement_round_trip_is_exact(tau, doppler, step):
    msg = through_cdr(conversions.measurement_message(1, tau, doppler, step, 1.0))
    assert conversions.measurement_from_message(msg, 1.0) == (tau, doppler, step, "uav2/base_link")


@given(angles, st.integers(1, 5000))
def test_command_round_trip(heading, step):
    msg = through_cdr(conversions.command_message(heading, step, 1.0))
    yaw, k = conversions.command_from_message(msg, 1.0)
    assert k == step and yaw == yaw_through_quaternion(heading)


def test_non_finite_or_null_command_reads_as_nan():
    msg = conversions.command_message(0.3, 2, 1.0)
    msg.quaternion.z = float("nan")
    assert math.isnan(conversions.command_from_message(msg, 1.0)[0])
    msg.quaternion.x = msg.quaternion.y = msg.quaternion.z = msg.quaternion.w = 0.0
    assert math.isnan(conversions.command_from_message(msg, 1.0)[0])


def test_diagnostics_carry_the_full_covariance_exactly():
    rng = np.random.default_rng(5)
    a = rng.standard_normal((4, 4))
    cov = a @ a.T
    status = diagnostics.status(diagnostics.FILTER_STATUS, diagnostics.OK, "x",
                                {"state_covariance": diagnostics.covariance_text(cov), "nis": 1.25})
    msg = through_cdr(diagnostics.diagnostics_message(3, 1.0, [status]))
    values = diagnostics.status_values(msg, diagnostics.FILTER_STATUS)
    assert np.array_equal(diagnostics.covariance_from_text(values["state_covariance"]), cov)
    assert float(values["nis"]) == 1.25 and diagnostics.step_of(msg, 1.0) == 3
    assert diagnostics.status_level(msg, diagnostics.FILTER_STATUS) == diagnostics.OK


def test_covariance_ellipse_axes_and_orientation():
    cov = np.array([[100.0, 0.0], [0.0, 25.0]])
    major, minor, yaw = markers.covariance_ellipse(cov, sigmas=2.0)
    assert major == pytest.approx(40.0) and minor == pytest.approx(20.0)
    assert abs(math.sin(yaw)) < 1e-12
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    _, _, yaw90 = markers.covariance_ellipse(rot @ cov @ rot.T)
    assert abs(abs(yaw90) - math.pi / 2) < 1e-9


def test_base_markers_show_estimate_ellipse_and_heading_arrows():
    arr = markers.base_markers(np.array([1.0, 2.0, 0, 0]), np.eye(4) * 9, np.array([[0.0, 0.0], [5.0, 5.0]]),
                               np.array([0.0, math.pi / 2]), 4, 1.0)
    kinds = [(m.ns, m.type) for m in arr.markers]
    assert ("estimate", markers.Marker.SPHERE) in kinds and ("estimate_covariance", markers.Marker.CYLINDER) in kinds
    arrows = [m for m in arr.markers if m.ns == "uavs"]
    assert len(arrows) == 2 and arrows[1].points[1].y > arrows[1].points[0].y


def test_topic_plan_and_qos():
    assert topics.uav_topic(0, topics.UAV_ODOM) == "/uav1/odom"
    assert topics.uav_index_from_namespace("/uav3") == 2 and topics.uav_index_from_namespace("/x") is None
    plan = topics.all_topics(3)
    assert plan["/uav3/cmd_heading"] == "geometry_msgs/msg/QuaternionStamped"
    assert len([t for t in plan if t.startswith("/uav")]) == 9
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    for profile in (qos.CONTROL, qos.CLOCK, qos.DIAGNOSTICS, qos.VISUALIZATION):
        assert profile.reliability == ReliabilityPolicy.RELIABLE
        assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_node_declares_every_scenario_parameter_with_a_descriptor(ros_env):
    import rclpy
    from rclpy.node import Node

    from uavtrack_core.scenario import PARAMETER_SPECS, ScenarioError
    from uavtrack_msgs_py.parameters import declare_scenario_parameters

    rclpy.init(args=["x", "--ros-args", "-p", "uav.speed:=12.0"])
    try:
        node = Node("contract_probe")
        scenario = declare_scenario_parameters(node)
        assert scenario.uav_speed == 12.0 and scenario.n_uavs == 2
        for name, spec in PARAMETER_SPECS.items():
            desc = node.describe_parameter(name)
            assert desc.description == spec.description and desc.read_only
        turn = node.describe_parameter("uav.turn_limit")
        assert "(0, 3.14159]" in turn.additional_constraints
        node.destroy_node()
        bad = Node("contract_probe_bad", parameter_overrides=[])
        bad.declare_parameter("unrelated", 1)
        node2 = Node("contract_probe2", cli_args=["--ros-args", "-p", "dt:=-1.0"])
        with pytest.raises(ScenarioError, match="'dt'"):
            declare_scenario_parameters(node2)
        node3 = Node("contract_probe3", cli_args=["--ros-args", "-p", "steps:=oops"])
        with pytest.raises(ScenarioError, match="'steps'"):
            declare_scenario_parameters(node3)
        for n in (bad, node2, node3):
            n.destroy_node()
    finally:
        rclpy.try_shutdown()
