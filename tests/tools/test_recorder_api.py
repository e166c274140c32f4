"""``BagRecorder`` inside an rclpy node of this process, with simulated time."""

from __future__ import annotations

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from uavtrack_tools.bag import BagRecorder, iter_mcap_ros2_messages, read_bag, read_metadata

SIM_SECONDS = 1000


def test_in_process_recorder_uses_sim_time_and_finds_late_topics(ros_env, tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    source = rclpy.create_node("sim_source", context=context)
    recorder_node = rclpy.create_node("recorder", context=context,
                                      parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    try:
        executor.add_node(source)
        executor.add_node(recorder_node)
        clock = source.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        recorder = BagRecorder(recorder_node, tmp_path / "sim", topics=["/late", "/clock"]).start()
        spin(executor, lambda: "/clock" in recorder.subscribed_topics)
        clock_message = Clock()
        clock_message.clock.sec = SIM_SECONDS
        clock.publish(clock_message)
        spin(executor, lambda: recorder_node.get_clock().now().nanoseconds >= SIM_SECONDS * 10**9)

        late = source.create_publisher(String, "/late", QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        for i in range(10):
            late.publish(String(data=str(i)))
        spin(executor, lambda: recorder.counts.get("/late", 0) == 10)
        summary = recorder.stop()
    finally:
        executor.shutdown()
        source.destroy_node()
        recorder_node.destroy_node()
        rclpy.try_shutdown(context=context)

    assert summary.message_count == recorder.counts["/late"] + recorder.counts["/clock"]
    assert read_metadata(tmp_path / "sim")["message_count"] == summary.message_count
    late_messages = read_bag(tmp_path / "sim", topics=["/late"])
    assert [m.message.data for m in late_messages] == [str(i) for i in range(10)]
    for message in late_messages:  # log time is the recorder's (simulated) clock, not the wall clock
        assert SIM_SECONDS * 10**9 <= message.log_time_ns < (SIM_SECONDS + 1) * 10**9
    assert len(list(iter_mcap_ros2_messages(tmp_path / "sim"))) == summary.message_count


def spin(executor, done, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, "condition not reached"
        executor.spin_once(timeout_sec=0.05)
