"""BagWriter.write_batch against write() one message at a time, and the messages and indexes read back."""

from __future__ import annotations

import hashlib
import random
from pathlib import Path

import pytest
from mcap.reader import make_reader

from uavtrack_tools.bag import iter_raw_messages, read_metadata
from uavtrack_tools.bag.storage import PRESETS, bag_storage
from uavtrack_tools.bag.writer import BagWriter

TOPICS = ("/a", "/b", "/c")


def messages(count: int = 3000) -> list[tuple]:
    """Random payloads on three topics, log times not quite in order, some with a publish time."""
    rng = random.Random(7)
    return [(TOPICS[i % 3], rng.randbytes(rng.randrange(8, 700)), 1_000 + 7 * i - i % 5, None if i % 4 else 3 + i)
            for i in range(count)]


def write(path: Path, storage, batched: bool, items: list[tuple]) -> str:
    """The bag's files hashed in name order; flushes at the same messages either way."""
    writer = BagWriter(path, storage, custom_data={"k": "v"})
    for topic in TOPICS:
        writer.add_topic(topic, "std_msgs/msg/String", [], "hash")
    for first in range(0, len(items), 97):
        batch = items[first:first + 97]
        if batched:
            writer.write_batch(batch)
        else:
            for item in batch:
                writer.write(*item)
        if first % 970 == 0:
            writer.flush()
    writer.close()
    digest = hashlib.sha256()
    for file in sorted(path.iterdir()):
        digest.update(file.name.encode() + file.read_bytes())
    return digest.hexdigest()


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("split", [(0, 0.0), (150_000, 0.0), (0, 5e-6)], ids=["whole", "by-size", "by-duration"])
def test_a_batch_writes_the_same_bag_as_its_messages_one_by_one(tmp_path, preset, split):
    storage = bag_storage(preset, None, *split)
    items = messages()
    bag = tmp_path / "batch" / "bag"            # the same name both ways: the files are named after it
    assert write(tmp_path / "one" / "bag", storage, False, items) == write(bag, storage, True, items)
    got = [(m.topic, m.message, m.log_time_ns, m.publish_time_ns) for m in iter_raw_messages(bag)]
    want = sorted(((t, d, log, log if pub is None else pub) for t, d, log, pub in items), key=lambda m: m[2])
    assert sorted(got, key=lambda m: (m[2], m[0], m[1])) == sorted(want, key=lambda m: (m[2], m[0], m[1]))
    metadata = read_metadata(bag)
    assert metadata["message_count"] == len(items)
    assert (len(metadata["relative_file_paths"]) > 1) == (split != (0, 0.0))
    for file in sorted(bag.glob("*.mcap")):
        with open(file, "rb") as stream:
            reader = make_reader(stream)
            per_channel: dict[int, list[int]] = {}
            for _schema, channel, message in reader.iter_messages(log_time_order=False):
                per_channel.setdefault(channel.id, []).append(message.sequence)
            for sequences in per_channel.values():     # per topic, counting on across files
                assert sequences == sorted(sequences)
