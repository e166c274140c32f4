"""A bag whose writer never closed it says so: ``bag info`` names the unfinished files, gives the files and
their size and the command that recovers the bag, and exits 1 (as ``ros2 bag info`` does for a bag without
valid metadata); no metadata.yaml ever describes a file still being written."""

from __future__ import annotations

from test_bag_offline import _write_bag

from conftest import run_uavtrack
from uavtrack_tools.bag import BagStorage, read_metadata, reindex_bag
from uavtrack_tools.bag.mcap_writer import McapWriterOptions


def test_info_of_a_bag_never_closed_says_so_and_how_to_recover_it(tmp_path):
    bag = tmp_path / "cut"
    writer = _write_bag(bag, 200, chunk_size=2048)
    writer.flush()                          # what a killed recorder leaves: complete chunks, no summary, no footer
    assert not (bag / "metadata.yaml").exists()
    info = run_uavtrack(["bag", "info", bag], env=None)
    assert info.returncode == 1, info.stderr
    assert "never closed" in info.stderr and "cut_0.mcap" in info.stderr and "Bag size:" in info.stderr
    assert f"uavtrack bag reindex {bag}" in info.stderr
    assert reindex_bag(bag).rebuilt
    recovered = run_uavtrack(["bag", "info", bag], env=None)
    assert recovered.returncode == 0, recovered.stderr
    assert 0 < read_metadata(bag)["message_count"] <= 400
    writer.close()


def test_a_split_describes_only_the_finished_files(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from uavtrack_tools.bag import BagWriter

    bag = tmp_path / "split"
    writer = BagWriter(bag, BagStorage(McapWriterOptions(chunk_size=1024), max_bagfile_size=4096))
    writer.add_topic("/text", "std_msgs/msg/String")
    for i in range(400):
        writer.write("/text", serialize_message(String(data="x" * 40 + str(i))), 1_000 + i)
    writer.flush()
    metadata = read_metadata(bag)           # written at the last split: the files before the current one
    listed = metadata["relative_file_paths"]
    assert len(listed) >= 2 and writer.path.name not in listed
    assert metadata["message_count"] == sum(f["message_count"] for f in metadata["files"]) > 0
    info = run_uavtrack(["bag", "info", bag], env=None)
    assert info.returncode == 1 and "never closed" in info.stderr and writer.path.name in info.stderr
    writer.close()
    closed = run_uavtrack(["bag", "info", bag], env=None)
    assert closed.returncode == 0 and "Messages:          400" in closed.stdout
