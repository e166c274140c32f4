"""``uavtrack topic pub`` into ``topic echo``, and ``uavtrack topic bw`` of a 20 Hz publisher."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from rclpy.serialization import serialize_message

from conftest import UAVTRACK, publisher_args, run_uavtrack

sys.path.insert(0, str(Path(__file__).resolve().parent))
from publisher_process import odometry  # noqa: E402  (the publisher's own messages, to size them)


def test_topic_pub_once_and_times_reach_topic_echo(ros_env, processes):
    echo = processes(UAVTRACK + ["topic", "echo", "/vec", "geometry_msgs/msg/Vector3Stamped"], ros_env)
    pub = run_uavtrack(["topic", "pub", "/vec", "geometry_msgs/Vector3Stamped",
                        "{header: {frame_id: map, stamp: now}, vector: {x: 1, y: -2.5}}", "--times", 3, "-r", 20],
                       ros_env)
    assert pub.returncode == 0, pub.stdout + pub.stderr
    assert "publisher: beginning loop" in pub.stdout
    assert re.search(r"^publishing #3: geometry_msgs\.msg\.Vector3Stamped\(header=std_msgs\.msg\.Header\(stamp="
                     r"builtin_interfaces\.msg\.Time\(sec=\d+, nanosec=\d+\), frame_id='map'\), vector="
                     r"geometry_msgs\.msg\.Vector3\(x=1\.0, y=-2\.5, z=0\.0\)\)$", pub.stdout, re.M), pub.stdout
    echo.wait_for(lambda line: echo.output.count("---") >= 3, timeout=30)
    stamps = re.findall(r"sec: (\d+)\n    nanosec: (\d+)", echo.output)
    assert len(stamps) == 3 and len(set(stamps)) == 3 and int(stamps[0][0]) > 0   # 'now' at each publication
    assert echo.output.count("vector:\n  x: 1.0\n  y: -2.5\n  z: 0.0") == 3, echo.output

    once = run_uavtrack(["topic", "pub", "/vec", "geometry_msgs/msg/Vector3Stamped", "vector: {z: 4}", "--once"],
                        ros_env)
    assert once.returncode == 0, once.stderr
    echo.wait_for("  z: 4.0", timeout=30)
    assert echo.interrupt() == 0


def test_topic_pub_refuses_bad_values_before_publishing(ros_env):
    bad_field = run_uavtrack(["topic", "pub", "/vec", "geometry_msgs/msg/Vector3Stamped", "{vectr: {x: 1}}"], ros_env)
    assert bad_field.returncode == 1 and "Failed to populate field: geometry_msgs/Vector3Stamped has no field " \
                                         "'vectr'" in bad_field.stderr, bad_field
    bad_type = run_uavtrack(["topic", "pub", "/vec", "geometry_msgs/msg/Nothing", "{}"], ros_env)
    assert bad_type.returncode == 1 and "The passed message type is invalid" in bad_type.stderr
    not_a_mapping = run_uavtrack(["topic", "pub", "/vec", "std_msgs/msg/String", "[1, 2]"], ros_env)
    assert not_a_mapping.returncode == 1 and "needs to be a dictionary" in not_a_mapping.stderr
    bad_qos = run_uavtrack(["topic", "pub", "/vec", "std_msgs/msg/String", "--qos-reliability", "often"], ros_env)
    assert bad_qos.returncode == 2 and "'often' is not one of" in bad_qos.stderr
    for result in (bad_field, bad_type, not_a_mapping):
        assert "publisher: beginning loop" not in result.stdout


def test_topic_bw_reports_the_serialized_size_and_rate(ros_env, processes):
    processes(publisher_args("--rate", 20), ros_env).wait_for("ready")
    result = run_uavtrack(["topic", "bw", "/odom", "--duration", 4], ros_env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("Subscribed to [/odom]\n")
    size = len(serialize_message(odometry(0)))    # every message of the publisher has this size
    reports = re.findall(r"^([0-9.]+) KB/s from (\d+) messages\n\tMessage size mean: ([0-9.]+) KB "
                         r"min: ([0-9.]+) KB max: ([0-9.]+) KB$", result.stdout, re.M)
    assert reports, result.stdout
    rate_kb, count, mean, smallest, largest = reports[-1]
    assert float(mean) == float(smallest) == float(largest) == round(size / 1000, 2)
    assert int(count) >= 40 and abs(float(rate_kb) - 20 * size / 1000) <= 0.1 * 20 * size / 1000, reports
