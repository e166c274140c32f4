"""A bag writer that meets a full file system counts only what is in the bag: its summary (what ``close``
returns, a run's ``bag_message_counts``) equals what a reader gets back after ``reindex``, whole bag or split,
and the metadata written at a split counts the finished files. The full disk is a file that refuses bytes past
a budget (ENOSPC), so no root is needed; ``tests/ros/test_full_disk.py`` runs the real thing on a tmpfs."""

from __future__ import annotations

import errno
import io
import random
import shutil

import pytest

from uavtrack_tools.bag import iter_raw_messages, read_metadata, reindex_bag
from uavtrack_tools.bag import writer as writer_module
from uavtrack_tools.bag.info import never_closed_text
from uavtrack_tools.bag.metadata import unfinished_files
from uavtrack_tools.bag.storage import bag_storage
from uavtrack_tools.bag.writer import BagWriter

TOPICS = ("/a", "/b", "/c")


class FullDisk:
    """``open`` for the writer's files: every file shares ``budget`` bytes; a write past it puts what fits
    and raises ENOSPC, as a full file system does."""

    def __init__(self, budget: int):
        self.left = budget

    def __call__(self, path, mode="r", *args, **kwargs):
        disk = self

        class Limited(io.FileIO):
            def write(self, data):
                if len(data) > disk.left:
                    fits, disk.left = disk.left, 0
                    if fits:
                        super().write(bytes(data[:fits]))
                    raise OSError(errno.ENOSPC, "No space left on device")
                disk.left -= len(data)
                return super().write(data)

        return io.BufferedWriter(Limited(path, "wb")) if mode == "wb" else open(path, mode, *args, **kwargs)


def fill(bag, storage, budget: int, count: int = 4000):
    """Write ``count`` random messages into ``bag`` on a disk of ``budget`` bytes, flushing now and then."""
    rng = random.Random(3)
    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(writer_module, "open", FullDisk(budget), raising=False)
    try:
        writer = BagWriter(bag, storage)
        for topic in TOPICS:
            writer.add_topic(topic, "std_msgs/msg/String", [], "hash")
        for i in range(count):
            writer.write(TOPICS[i % 3], rng.randbytes(rng.randrange(8, 400)), 1_000 + 10 * i)
            if i % 50 == 49:
                writer.flush()
        summary = writer.close()
    finally:
        monkeypatch.undo()
    assert writer.stopped == "no space left on device"
    return summary


def read_counts(bag) -> dict[str, int]:
    counts: dict[str, int] = {}
    for m in iter_raw_messages(bag):
        counts[m.topic] = counts.get(m.topic, 0) + 1
    return counts


@pytest.mark.parametrize("split", [0, 100_000], ids=["one-file", "split"])
def test_a_full_disk_leaves_counts_of_the_messages_in_the_bag(tmp_path, split):
    bag = tmp_path / "bag"
    summary = fill(bag, bag_storage(None, None, split), budget=250_000)
    counted = {t.name: t.message_count for t in summary.topics}
    unfinished = unfinished_files(bag)
    assert unfinished, "the disk filled before the end: the bag was never closed"
    text = never_closed_text(bag, unfinished)
    copy = tmp_path / "copy"
    shutil.copytree(bag, copy)
    reindex_bag(copy)
    in_bag = read_counts(copy)
    assert 0 < sum(in_bag.values()) < 4000 and counted == in_bag
    assert sum(f.message_count for f in summary.files) == sum(in_bag.values())
    assert f"Messages:          {sum(in_bag.values())} readable" in text
    assert all(f"Topic: {topic} | Count: {n}" in text for topic, n in in_bag.items())
    if split:                     # the metadata written at the last split counts the files finished by then
        metadata = read_metadata(bag)
        finished = metadata["relative_file_paths"]
        assert finished and len(finished) < len(list(bag.glob("*.mcap")))
        assert metadata["message_count"] == sum(f.message_count for f in summary.files[:len(finished)])
