"""``uavtrack bag record`` against a live graph: counts, decoding, QoS, split and compressed recordings,
SIGINT/SIGTERM and SIGKILL."""

from __future__ import annotations

import signal
import time

import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader

from conftest import UAVTRACK, publisher_args, run_uavtrack
from uavtrack_tools.bag import iter_messages, mcap_statistics, read_bag, read_metadata
from uavtrack_tools.bag.reader import check_finished

N_ODOM, N_CHATTER, N_LATCHED = 300, 120, 5


def _topic_counts(metadata) -> dict[str, int]:
    return {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}


def test_record_counts_decoding_and_qos(ros_env, processes, tmp_path):
    # the latched messages are published before the recorder exists: transient_local must fetch them
    publisher = processes(publisher_args("--latched", N_LATCHED, "--odom", N_ODOM, "--chatter", N_CHATTER), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "bag"
    recorder = processes(UAVTRACK + ["bag", "record", "/odom", "/chatter", "/latched", "-o", bag], ros_env)
    for topic in ("/odom", "/chatter", "/latched"):
        recorder.wait_for(f"Subscribed to topic '{topic}'")
    publisher.wait_for("published", timeout=60)  # every message acknowledged by the recorder's readers
    assert recorder.interrupt(signal.SIGINT) == 0, recorder.output
    assert "Subscribed to topic '/latched' (std_msgs/msg/String, reliable, transient_local)" in recorder.output

    metadata = read_metadata(bag)
    expected = {"/odom": N_ODOM, "/chatter": N_CHATTER, "/latched": N_LATCHED}
    assert _topic_counts(metadata) == expected
    assert metadata["message_count"] == sum(expected.values())
    assert metadata["version"] == 9 and metadata["storage_identifier"] == "mcap" and metadata["ros_distro"] == "jazzy"
    assert metadata["relative_file_paths"] == ["bag_0.mcap"]
    assert metadata["files"][0]["message_count"] == sum(expected.values())

    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in metadata["topics_with_message_count"]}
    assert topics["/latched"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert topics["/odom"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/odom"]["type_description_hash"].startswith("RIHS01_")

    statistics = mcap_statistics(bag)
    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        header, summary = reader.get_header(), reader.get_summary()
    assert header.profile == "ros2"
    channel_counts = {summary.channels[cid].topic: n for cid, n in statistics.channel_message_counts.items()}
    assert channel_counts == expected
    assert statistics.message_start_time == metadata["starting_time"]["nanoseconds_since_epoch"]
    schema = next(s for s in summary.schemas.values() if s.name == "nav_msgs/msg/Odometry")
    assert schema.encoding == "ros2msg"
    for dependency in ("MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: geometry_msgs/TwistWithCovariance"):
        assert dependency in schema.data.decode()
    channel = next(c for c in summary.channels.values() if c.topic == "/latched")
    assert "transient_local" in channel.metadata["offered_qos_profiles"]

    decoded = list(read_ros2_messages(str(bag / "bag_0.mcap")))
    assert len(decoded) == sum(expected.values())
    odom_x = sorted(m.ros_msg.pose.pose.position.x for m in decoded if m.channel.topic == "/odom")
    assert odom_x == [float(i) for i in range(N_ODOM)]

    by_rclpy = list(iter_messages(bag))
    assert len(by_rclpy) == sum(expected.values())
    latched = sorted(m.message.data for m in by_rclpy if m.topic == "/latched")
    assert latched == sorted(f"latched {i}" for i in range(N_LATCHED))
    assert all(m.log_time_ns > 0 and m.publish_time_ns > 0 for m in by_rclpy)

    info = run_uavtrack(["bag", "info", bag], ros_env)
    assert info.returncode == 0, info.stderr
    assert f"Messages:          {sum(expected.values())}" in info.stdout
    assert f"Topic: /odom | Type: nav_msgs/msg/Odometry | Count: {N_ODOM} | Serialization Format: cdr" in info.stdout


def test_sigterm_mid_recording_leaves_a_finished_bag(ros_env, processes, tmp_path):
    publisher = processes(publisher_args("--rate", 100), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "live"
    recorder = processes(UAVTRACK + ["bag", "record", "-a", "-o", bag], ros_env)
    recorder.wait_for("Subscribed to topic '/odom'")
    publisher.wait_for(lambda line: line.startswith("sent ") and int(line.split()[1]) >= 100, timeout=60)
    assert recorder.interrupt(signal.SIGTERM) == 0, recorder.output

    metadata = read_metadata(bag)
    recorded = _topic_counts(metadata)["/odom"]
    assert recorded > 50
    statistics = mcap_statistics(bag)
    assert statistics is not None and statistics.message_count == metadata["message_count"]
    stamps = [m.message.header.stamp.sec for m in read_bag(bag, topics=["/odom"])]
    assert stamps == list(range(stamps[0], stamps[0] + recorded))  # nothing lost between first and last


def test_sigkill_loses_at_most_the_last_flush_period(ros_env, processes, tmp_path):
    """The claim of docs/recording.md: after SIGKILL, reindex recovers every message logged
    more than one flush period before the kill, without gaps."""
    flush_period = 0.25
    publisher = processes(publisher_args("--rate", 200), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "killed"
    recorder = processes(UAVTRACK + ["bag", "record", "/odom", "-o", bag, "--flush-period", flush_period], ros_env)
    recorder.wait_for("Subscribed to topic '/odom'")
    # a few flush periods of data (200 Hz: 0.25 s is 50 messages)
    publisher.wait_for(lambda line: line.startswith("sent ") and int(line.split()[1]) >= 300, timeout=60)
    killed_at_ns = time.time_ns()
    recorder.kill()

    # no metadata before the bag is closed (or split), as rosbag2: nothing looks closed that is not
    assert not (bag / "metadata.yaml").exists() and (bag / "killed_0.mcap").is_file()
    assert mcap_statistics_or_none(bag) is None  # no summary: the file was cut
    info = run_uavtrack(["bag", "info", bag], ros_env)
    assert info.returncode == 1 and "never closed" in info.stderr and f"uavtrack bag reindex {bag}" in info.stderr

    result = run_uavtrack(["bag", "reindex", bag], ros_env)
    assert result.returncode == 0, result.stderr
    assert "rebuilt" in result.stdout
    assert (bag / "killed_0.mcap.truncated").is_file()
    metadata = read_metadata(bag)
    messages = read_bag(bag, topics=["/odom"])
    assert _topic_counts(metadata)["/odom"] == len(messages) == mcap_statistics(bag).message_count
    stamps = [m.message.header.stamp.sec for m in messages]
    assert stamps == list(range(stamps[0], stamps[0] + len(stamps)))
    slack_ns = int((flush_period + 0.35) * 1e9)  # one flush period plus scheduling slack on a busy machine
    assert messages[-1].log_time_ns >= killed_at_ns - slack_ns


@pytest.mark.parametrize("options, check", [
    (["--max-bag-duration", "0.5", "--storage-preset-profile", "zstd_small"], "duration"),
    (["--max-bag-size", "16384", "--storage-preset-profile", "fastwrite"], "size"),
])
def test_a_split_compressed_recording_loses_no_message_at_a_boundary(ros_env, processes, tmp_path, options, check):
    publisher = processes(publisher_args("--rate", 200), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "split"
    recorder = processes(UAVTRACK + ["bag", "record", "/odom", "-o", bag, "--flush-period", 0.1, *options], ros_env)
    recorder.wait_for("Subscribed to topic '/odom'")
    publisher.wait_for(lambda line: line.startswith("sent ") and int(line.split()[1]) >= 500, timeout=60)
    assert recorder.interrupt(signal.SIGINT) == 0, recorder.output

    metadata = read_metadata(bag)
    files = metadata["files"]
    assert len(files) >= 3 and metadata["relative_file_paths"] == [f"split_{k}.mcap" for k in range(len(files))]
    check_finished(bag)   # every file has its summary and footer
    for entry in files:
        with open(bag / entry["path"], "rb") as stream:
            assert make_reader(stream).get_summary().statistics.message_count == entry["message_count"]
        if check == "duration":
            assert entry["duration"]["nanoseconds"] <= 500_000_000
    if check == "size":
        assert all((bag / entry["path"]).stat().st_size >= 16384 for entry in files[:-1])
    stamps = [m.message.header.stamp.sec for m in read_bag(bag, topics=["/odom"])]
    assert len(stamps) == metadata["message_count"] == sum(f["message_count"] for f in files) > 400
    assert stamps == list(range(stamps[0], stamps[0] + len(stamps)))   # none lost or doubled at a boundary
    with AnyReader([bag]) as reader:
        assert reader.message_count == len(stamps)
    assert f"({len(files)} files)" in recorder.output


def test_sigkill_of_a_split_recording_is_recovered_file_by_file(ros_env, processes, tmp_path):
    flush_period = 0.25
    publisher = processes(publisher_args("--rate", 200), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "killed"
    recorder = processes(UAVTRACK + ["bag", "record", "/odom", "-o", bag, "--flush-period", flush_period,
                                     "--max-bag-duration", 0.5, "--storage-preset-profile", "zstd_fast"], ros_env)
    recorder.wait_for("Subscribed to topic '/odom'")
    publisher.wait_for(lambda line: line.startswith("sent ") and int(line.split()[1]) >= 400, timeout=60)
    killed_at_ns = time.time_ns()
    recorder.kill()

    listed = read_metadata(bag)["relative_file_paths"]     # the finished files, as of the last split
    assert len(listed) >= 2 and _topic_counts(read_metadata(bag))["/odom"] > 0
    # the kill can land between the next file's creation and the metadata that lists the one before it
    on_disk = sorted((p.name for p in bag.glob("killed_*.mcap")), key=lambda name: int(name[7:-5]))
    assert on_disk[:len(listed)] == listed and 1 <= len(on_disk) - len(listed) <= 2, (on_disk, listed)
    result = run_uavtrack(["bag", "reindex", bag], ros_env)
    assert result.returncode == 0, result.stderr
    assert f"{on_disk[-1]}: cut off" in result.stdout and (bag / f"{on_disk[-1]}.truncated").is_file(), result.stdout
    metadata = read_metadata(bag)
    assert metadata["relative_file_paths"] == on_disk
    messages = read_bag(bag, topics=["/odom"])
    stamps = [m.message.header.stamp.sec for m in messages]
    assert len(stamps) == metadata["message_count"] and stamps == list(range(stamps[0], stamps[0] + len(stamps)))
    assert messages[-1].log_time_ns >= killed_at_ns - int((flush_period + 0.35) * 1e9)


def mcap_statistics_or_none(bag):
    try:
        return mcap_statistics(bag)
    except Exception:
        return None


def test_record_compression_sets_the_chunks_compression(ros_env, processes, tmp_path):
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    publisher = processes(publisher_args("--rate", 200), ros_env)
    publisher.wait_for("ready")
    bag = tmp_path / "lz4"
    recorder = processes(UAVTRACK + ["bag", "record", "/odom", "-o", bag, "--flush-period", 0.1, "--compression",
                                     "lz4"], ros_env)
    recorder.wait_for("Subscribed to topic '/odom'")
    publisher.wait_for(lambda line: line.startswith("sent ") and int(line.split()[1]) >= 100, timeout=60)
    assert recorder.interrupt(signal.SIGINT) == 0, recorder.output
    with open(bag / "lz4_0.mcap", "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
    # a chunk that compression would not shrink is stored as it is (the writer's force_compression is off)
    assert chunks and {c.compression for c in chunks} <= {"lz4", ""}, {c.compression for c in chunks}
    assert any(c.compression == "lz4" for c in chunks)
