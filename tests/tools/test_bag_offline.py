"""Bag writing, reading, reindexing and the CLI's usage errors, without a ROS graph."""

from __future__ import annotations

import shutil

import pytest
from mcap_ros2._dynamic import generate_dynamic
from nav_msgs.msg import Odometry
from rclpy.duration import Infinite
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from conftest import run_uavtrack
from uavtrack_tools.bag import (
    BagExists,
    BagStorage,
    BagWriter,
    McapWriterOptions,
    mcap_statistics,
    read_bag,
    read_metadata,
    reindex_bag,
)
from uavtrack_tools.cli import build_parser
from uavtrack_tools.ros.msgdefs import SEPARATOR, UnknownMessageType, message_class, schema_text
from uavtrack_tools.ros.qos import profile_to_dict, profiles_from_yaml, profiles_to_yaml


def test_schema_text_holds_every_dependency_once_in_ros2msg_form():
    text = schema_text("nav_msgs/msg/Odometry")
    names = [line[len("MSG: "):] for line in text.splitlines() if line.startswith("MSG: ")]
    assert names == ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
                     "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
                     "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"]
    assert text.count(SEPARATOR + "\nMSG: ") == len(names)
    assert "nav_msgs/msg/Odometry" in generate_dynamic("nav_msgs/msg/Odometry", text)
    assert message_class("nav_msgs/msg/Odometry") is Odometry
    with pytest.raises(UnknownMessageType, match="not installed"):
        message_class("no_such_pkg/msg/Thing")


def test_offered_qos_yaml_round_trips_with_rosbag2_infinite_durations():
    profile = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Infinite)
    as_dict = profile_to_dict(profile)
    assert as_dict["reliability"] == "best_effort" and as_dict["history"] == "keep_last" and as_dict["depth"] == 7
    assert as_dict["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert profiles_from_yaml(profiles_to_yaml([as_dict])) == [as_dict]


def _write_bag(path, count: int, chunk_size: int = 4096):
    writer = BagWriter(path, BagStorage(McapWriterOptions(chunk_size=chunk_size)))
    writer.add_topic("/odom", "nav_msgs/msg/Odometry", [profile_to_dict(QoSProfile(depth=10))])
    writer.add_topic("/text", "std_msgs/msg/String")
    for i in range(count):
        odometry = Odometry()
        odometry.header.stamp.sec = i
        writer.write("/odom", serialize_message(odometry), 1_000 + 10 * i, 900 + 10 * i)
        writer.write("/text", serialize_message(String(data=str(i))), 1_005 + 10 * i)
    return writer


def test_written_bag_reads_back_with_both_decoders_and_consistent_counts(tmp_path):
    summary = _write_bag(tmp_path / "b", 50).close()
    metadata = read_metadata(tmp_path / "b")
    assert metadata["message_count"] == summary.message_count == mcap_statistics(tmp_path / "b").message_count == 100
    assert metadata["starting_time"]["nanoseconds_since_epoch"] == 1_000
    assert metadata["duration"]["nanoseconds"] == 1_005 + 490 - 1_000
    messages = read_bag(tmp_path / "b")
    assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
    assert [m.message.data for m in messages if m.topic == "/text"] == [str(i) for i in range(50)]
    assert messages[0].publish_time_ns == 900
    assert len(read_bag(tmp_path / "b", decoder="mcap")) == 100
    with pytest.raises(BagExists):
        BagWriter(tmp_path / "b")


def test_reindex_recovers_the_complete_chunks_of_a_cut_file(tmp_path):
    writer = _write_bag(tmp_path / "cut", 400, chunk_size=2048)
    writer.flush()
    assert not (tmp_path / "cut" / "metadata.yaml").exists()   # written at a split and at close only
    # the state a SIGKILL leaves: everything flushed so far is on disk, no summary, no footer
    shutil.copy(writer.path, tmp_path / "cut.mcap.partial")
    writer.close()
    partial = (tmp_path / "cut.mcap.partial").read_bytes()
    (tmp_path / "cut" / "cut_0.mcap").write_bytes(partial[: int(len(partial) * 0.6)])

    result = reindex_bag(tmp_path / "cut")
    assert result.rebuilt and (tmp_path / "cut" / "cut_0.mcap.truncated").is_file()
    messages = read_bag(tmp_path / "cut", topics=["/odom"])
    stamps = [m.message.header.stamp.sec for m in messages]
    assert 100 < len(stamps) < 400 and stamps == list(range(len(stamps)))
    metadata = read_metadata(tmp_path / "cut")
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}
    assert counts["/odom"] == len(stamps) and metadata["message_count"] == mcap_statistics(tmp_path / "cut").message_count
    odom = next(t for t in metadata["topics_with_message_count"] if t["topic_metadata"]["name"] == "/odom")
    assert odom["topic_metadata"]["offered_qos_profiles"][0]["depth"] == 10

    again = reindex_bag(tmp_path / "cut")  # a finished file: metadata only
    assert not again.rebuilt and again.summary.message_count == metadata["message_count"]


def test_bag_info_and_reindex_name_what_is_wrong(tmp_path):
    missing = run_uavtrack(["bag", "info", tmp_path / "nonexistent"], env=None)
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    (tmp_path / "empty").mkdir()
    no_metadata = run_uavtrack(["bag", "info", tmp_path / "empty"], env=None)
    assert no_metadata.returncode == 2 and "uavtrack bag reindex" in no_metadata.stderr
    no_mcap = run_uavtrack(["bag", "reindex", tmp_path / "empty"], env=None)
    assert no_mcap.returncode == 2 and "no .mcap" in no_mcap.stderr

    _write_bag(tmp_path / "ok", 3).close()
    info = run_uavtrack(["bag", "info", tmp_path / "ok"], env=None)
    assert info.returncode == 0
    for line in ("Files:             ok_0.mcap", "Storage id:        mcap", "Messages:          6",
                 "Duration:          0.000000025s",
                 "Topic information: Topic: /odom | Type: nav_msgs/msg/Odometry | Count: 3 | Serialization Format: cdr",
                 "                   Topic: /text | Type: std_msgs/msg/String | Count: 3 | Serialization Format: cdr"):
        assert line in info.stdout.splitlines(), info.stdout


@pytest.mark.parametrize("argv", [[], ["topic"], ["bag"], ["node"], ["bag", "record"], ["bag", "record", "-a", "/x"],
                                  ["topic", "hz", "/x", "--window", "0"], ["topic", "frobnicate"], ["bag", "convert"],
                                  ["bag", "convert", "-i", "a", "mcap", "extra", "-o", "o.yaml"],
                                  ["bag", "convert", "-i", "a", "db3", "-o", "o.yaml"],
                                  ["bag", "record", "-a", "--max-bag-size", "-1"]])
def test_usage_errors_exit_with_status_2(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        from uavtrack_tools.cli import main
        main(argv)
    assert exit_info.value.code == 2


@pytest.mark.parametrize("argv", [[], ["topic"], ["topic", "list"], ["topic", "echo"], ["topic", "hz"],
                                  ["topic", "info"], ["node"], ["node", "list"], ["bag"], ["bag", "record"],
                                  ["bag", "info"], ["bag", "reindex"], ["bag", "convert"], ["bag", "play"]])
def test_help_at_every_level(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(argv + ["--help"])
    assert exit_info.value.code == 0
    assert "usage: uavtrack" in capsys.readouterr().out
