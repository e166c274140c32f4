"""Split bags and lone MCAP files written by this recorder, without a ROS graph: the split rules, metadata.yaml's
``files``, no message lost or doubled at a boundary, reindex of a cut split bag and of a corrupt file."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from conftest import run_uavtrack
from uavtrack_tools.bag import (
    CUSTOM_DATA_RECORD,
    BagStorage,
    BagWriter,
    McapWriterOptions,
    NotABag,
    bag_storage,
    mcap_statistics,
    read_bag,
    read_custom_data,
    read_metadata,
    reindex_bag,
    storage_files,
)
from uavtrack_tools.bag.playlist import PlayError, load_playlist
from uavtrack_tools.bag.reader import check_finished

CUSTOM = {"uavtrack.seed": "7"}
STEP_NS = 10_000_000   # one message every 10 ms of log time


def odometry(i: int) -> bytes:
    message = Odometry()
    message.header.stamp.sec = i
    return serialize_message(message)


def write_split(path: Path, count: int, storage: BagStorage, flush_every: int = 0) -> BagWriter:
    """``count`` Odometry messages, the n-th logged at n * 10 ms; ``flush_every``: close a chunk that often, as
    the recorder does every flush period."""
    writer = BagWriter(path, storage, custom_data=CUSTOM)
    writer.add_topic("/odom", "nav_msgs/msg/Odometry")
    writer.add_topic("/quiet", "std_msgs/msg/String")
    for i in range(count):
        writer.write("/odom", odometry(i), 1_000_000_000 + STEP_NS * i, 7 + i)
        if flush_every and i % flush_every == flush_every - 1:
            writer.flush()
    return writer


def file_statistics(path: Path):
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        return summary, {r.name: dict(r.metadata) for r in reader.iter_metadata()}


def stamps(bag) -> list[int]:
    return [m.message.header.stamp.sec for m in read_bag(bag, topics=["/odom"])]


def test_a_size_split_bag_lists_every_finished_file_and_loses_no_message(tmp_path):
    storage = BagStorage(McapWriterOptions(chunk_size=4096, compression="none"), max_bagfile_size=20_000)
    write_split(tmp_path / "s", 1000, storage).close()
    metadata = read_metadata(tmp_path / "s")
    names = [f"s_{k}.mcap" for k in range(len(metadata["files"]))]
    assert len(names) > 5 and metadata["relative_file_paths"] == names == [f["path"] for f in metadata["files"]]
    assert sorted(p.name for p in (tmp_path / "s").glob("*.mcap")) == sorted(names)
    for entry in metadata["files"]:   # each a complete MCAP file whose statistics are what metadata.yaml says
        summary, found = file_statistics(tmp_path / "s" / entry["path"])
        stats = summary.statistics
        assert entry["message_count"] == stats.message_count > 0
        assert entry["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time
        assert entry["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
        assert {c.topic for c in summary.channels.values()} == {"/odom", "/quiet"}
        assert found[CUSTOM_DATA_RECORD] == CUSTOM and "serialized_metadata" in found["rosbag2"]
    for entry in metadata["files"][:-1]:   # a file is split off once it has reached the size, as rosbag2 splits
        assert (tmp_path / "s" / entry["path"]).stat().st_size >= 20_000
    assert sum(f["message_count"] for f in metadata["files"]) == metadata["message_count"] == 1000
    assert metadata["duration"]["nanoseconds"] == 999 * STEP_NS
    assert stamps(tmp_path / "s") == list(range(1000))   # across every boundary: none lost, none twice
    assert mcap_statistics(tmp_path / "s").message_count == 1000
    assert read_custom_data(tmp_path / "s") == CUSTOM


def test_a_duration_split_starts_a_file_at_the_first_message_past_the_limit(tmp_path):
    write_split(tmp_path / "d", 500, BagStorage(max_bagfile_duration_ns=1_000_000_000)).close()
    files = read_metadata(tmp_path / "d")["files"]
    assert [f["message_count"] for f in files] == [101, 101, 101, 101, 96]
    for entry in files:
        assert entry["duration"]["nanoseconds"] == (entry["message_count"] - 1) * STEP_NS <= 1_000_000_000
    assert stamps(tmp_path / "d") == list(range(500))


def test_a_lone_file_of_a_split_bag_is_a_bag_of_its_own(tmp_path):
    write_split(tmp_path / "s", 600, BagStorage(McapWriterOptions(chunk_size=4096), max_bagfile_size=20_000)).close()
    lone = tmp_path / "s" / "s_1.mcap"
    metadata = read_metadata(lone)
    summary, _ = file_statistics(lone)
    assert metadata["relative_file_paths"] == ["s_1.mcap"] and storage_files(lone) == [lone]
    assert metadata["message_count"] == summary.statistics.message_count
    assert metadata["custom_data"] == CUSTOM and metadata["ros_distro"] == "jazzy"
    first = metadata["starting_time"]["nanoseconds_since_epoch"]
    assert stamps(lone)[0] == (first - 1_000_000_000) // STEP_NS
    assert load_playlist(lone).message_count == metadata["message_count"]
    info = run_uavtrack(["bag", "info", lone], env=None)
    assert info.returncode == 0 and "Files:             s_1.mcap" in info.stdout, info.stderr
    refused = run_uavtrack(["bag", "reindex", lone], env=None)
    assert refused.returncode == 2, refused
    assert "is a file; a rosbag2 bag is a directory" in refused.stderr and f"uavtrack bag reindex {tmp_path / 's'}" \
        in refused.stderr, refused.stderr


def cut(path: Path, fraction: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def test_reindex_of_a_killed_split_recording_recovers_every_complete_chunk(tmp_path):
    """The state a SIGKILL leaves: the files before the last finished, the last one without summary (its chunks
    flushed every 20 messages: the last 10 of 1010 were in the chunk in progress) and cut inside the last
    flushed chunk's message index, metadata.yaml from the last split (the files finished, with their counts)."""
    storage = BagStorage(McapWriterOptions(chunk_size=1 << 20), max_bagfile_size=30_000)
    writer = write_split(tmp_path / "k", 1010, storage, flush_every=20)
    bag = tmp_path / "k"
    last = writer.path
    assert writer.path.name != "k_0.mcap"
    shutil.copy(last, tmp_path / "partial")   # what is on disk now: the flushed chunks of the last file
    early = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    writer.close()
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": early}))
    last.write_bytes((tmp_path / "partial").read_bytes()[:-100])   # and the last chunk cut
    assert early["message_count"] == sum(f["message_count"] for f in early["files"]) > 0
    assert last.name not in [f["path"] for f in early["files"]]
    with pytest.raises(PlayError, match=f"'{last}' is not finished .* uavtrack bag reindex {bag}"):
        load_playlist(bag)

    result = reindex_bag(bag)
    rebuilt = [r for r in result.files if r.rebuilt]
    assert [r.path for r in rebuilt] == [last] and (bag / f"{last.name}.truncated").is_file()
    assert rebuilt[0].dropped_bytes > 0 and rebuilt[0].kept_chunks >= 1
    assert f"dropped the last {rebuilt[0].dropped_bytes} bytes" in rebuilt[0].describe()
    recovered = stamps(bag)
    assert recovered == list(range(1000))
    metadata = read_metadata(bag)
    assert metadata["relative_file_paths"] == [f["path"] for f in early["files"]] + [last.name]
    assert metadata["message_count"] == len(recovered) == sum(f["message_count"] for f in metadata["files"])
    assert metadata["custom_data"] == CUSTOM and metadata["ros_distro"] == "jazzy"
    check_finished(bag)   # every file finished now


def test_a_corrupt_file_in_a_split_set_is_named_and_reindex_reads_the_rest(tmp_path):
    write_split(tmp_path / "c", 900, BagStorage(McapWriterOptions(chunk_size=4096), max_bagfile_size=20_000)).close()
    bag = tmp_path / "c"
    counts = {f["path"]: f["message_count"] for f in read_metadata(bag)["files"]}
    (bag / "c_1.mcap").write_bytes(b"not an mcap file at all" * 100)
    with pytest.raises(NotABag, match=r"c_1.mcap' is not an MCAP file"):
        check_finished(bag)
    played = run_uavtrack(["bag", "play", bag], env=None)
    assert played.returncode == 2 and "c_1.mcap' is not an MCAP file" in played.stderr, played.stderr

    reindexed = run_uavtrack(["bag", "reindex", bag], env=None)
    assert reindexed.returncode == 2, reindexed
    assert "c_1.mcap: left out of metadata.yaml" in reindexed.stderr and "not an MCAP file" in reindexed.stderr
    kept = [name for name in counts if name != "c_1.mcap"]
    metadata = read_metadata(bag)
    assert metadata["relative_file_paths"] == kept
    assert metadata["message_count"] == sum(counts[name] for name in kept)
    assert f"Wrote metadata.yaml: {metadata['message_count']} messages on 2 topics in {len(kept)} files" \
        in reindexed.stdout
    recovered = stamps(bag)
    assert len(recovered) == metadata["message_count"] and recovered == sorted(recovered)
    (bag / "c_1.mcap").unlink()
    (bag / "c_2.mcap").unlink()
    missing = run_uavtrack(["bag", "info", bag], env=None)
    assert missing.returncode == 2 and "c_2.mcap', listed in" in missing.stderr and "is missing" in missing.stderr


def test_a_cut_lone_file_says_how_to_make_a_bag_of_it(tmp_path):
    write_split(tmp_path / "w", 50, BagStorage()).close()
    lone = tmp_path / "alone.mcap"
    lone.write_bytes((tmp_path / "w" / "w_0.mcap").read_bytes()[:-50])
    info = run_uavtrack(["bag", "info", lone], env=None)
    assert info.returncode == 2 and "is not finished" in info.stderr
    assert f"mkdir alone && mv {lone} alone/ && uavtrack bag reindex alone" in info.stderr, info.stderr
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    for verb in ("info", "play"):
        result = run_uavtrack(["bag", verb, text], env=None)
        assert result.returncode == 2 and "notes.mcap' is not an MCAP file" in result.stderr, result.stderr


def test_split_options_of_bag_storage_and_the_recorder_share_their_checks():
    assert bag_storage(max_bagfile_size=1024, max_bagfile_duration_s=0.25) == BagStorage(
        McapWriterOptions(), 1024, 250_000_000)
