"""Read bags back: raw CDR records, rclpy-decoded messages, or mcap_ros2-decoded messages.

Every reader takes a bag directory (all its files, split or not) or a lone MCAP file, and yields the
messages of all files in log-time order (ties in file order, then in each file's order), as rosbag2's
sequential reader reads a split bag.
"""

from __future__ import annotations

import heapq
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from mcap.reader import make_reader
from mcap.records import Statistics

from uavtrack_tools.bag.mcap_summary import check_magic, read_file_summary, read_metadata
from uavtrack_tools.bag.metadata import CUSTOM_DATA_RECORD, NotABag, storage_files
from uavtrack_tools.ros.msgdefs import message_class


@dataclass
class BagMessage:
    """One message of a bag; ``message`` is raw CDR bytes or a decoded message object."""

    topic: str
    type: str
    message: Any
    log_time_ns: int
    publish_time_ns: int


def _mcap_files(bag) -> list[Path]:
    files = storage_files(bag)
    if not files:
        raise NotABag(f"'{bag}' contains no .mcap file")
    return files


def _merged(streams: list[Iterator[BagMessage]]) -> Iterator[BagMessage]:
    return streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m.log_time_ns)


def iter_raw_messages(bag, topics: Iterable[str] | None = None,
                      start_ns: int | None = None) -> Iterator[BagMessage]:
    """Messages in log-time order with ``message`` as CDR bytes, from log time ``start_ns`` on if given."""
    wanted = None if topics is None else list(topics)

    def file_messages(stream):
        for schema, channel, message in make_reader(stream).iter_messages(topics=wanted, starting_at=start_ns):
            yield BagMessage(channel.topic, schema.name if schema else "", message.data, message.log_time,
                             message.publish_time)

    with ExitStack() as files:
        yield from _merged([file_messages(files.enter_context(open(p, "rb"))) for p in _mcap_files(bag)])


def iter_messages(bag, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages decoded by ``rclpy.serialization.deserialize_message`` into installed classes."""
    from rclpy.serialization import deserialize_message

    classes: dict[str, type] = {}
    for raw in iter_raw_messages(bag, topics):
        cls = classes.get(raw.type) or classes.setdefault(raw.type, message_class(raw.type))
        raw.message = deserialize_message(raw.message, cls)
        yield raw


def iter_mcap_ros2_messages(bag, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages decoded by mcap_ros2 from the schemas stored in the files (no ROS install needed)."""
    from mcap_ros2.decoder import DecoderFactory

    wanted = None if topics is None else list(topics)

    def file_messages(stream):
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=wanted):
            yield BagMessage(channel.topic, schema.name, decoded, message.log_time, message.publish_time)

    with ExitStack() as files:
        yield from _merged([file_messages(files.enter_context(open(p, "rb"))) for p in _mcap_files(bag)])


def read_bag(bag, topics: Iterable[str] | None = None, decoder: str = "rclpy") -> list[BagMessage]:
    """All messages of a bag; ``decoder`` is ``rclpy``, ``mcap`` (mcap_ros2) or ``raw``."""
    readers = {"rclpy": iter_messages, "mcap": iter_mcap_ros2_messages, "raw": iter_raw_messages}
    if decoder not in readers:
        raise ValueError(f"decoder must be one of {sorted(readers)}, not {decoder!r}")
    return list(readers[decoder](bag, topics))


def check_finished(bag) -> None:
    """NotABag naming the first file of ``bag`` that is not an MCAP file or not finished, with how to repair it."""
    for path in _mcap_files(bag):
        read_file_summary(path, bag)


def _file_statistics(path: Path) -> tuple[Statistics, dict[int, str]] | None:
    check_magic(path)
    with open(path, "rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except Exception:  # no footer or magic at the end: a cut file
            return None
    if summary is None or summary.statistics is None:
        return None
    return summary.statistics, {cid: c.topic for cid, c in summary.channels.items()}


def mcap_statistics(bag) -> Statistics | None:
    """The Statistics record of the bag: of its one file, or every file's added up (channel ids: those of the
    first file holding each topic); None if a file is not finished (NotABag for one that is not MCAP)."""
    found = [_file_statistics(path) for path in _mcap_files(bag)]
    if any(entry is None for entry in found):
        return None
    if len(found) == 1:
        return found[0][0]
    total = Statistics(attachment_count=0, channel_count=0, channel_message_counts={}, chunk_count=0,
                       message_count=0, metadata_count=0, message_start_time=0, message_end_time=0, schema_count=0)
    ids: dict[str, int] = {}
    for statistics, topics in found:
        for channel_id, topic in topics.items():
            if topic not in ids:
                ids[topic] = channel_id if channel_id not in ids.values() else max(ids.values()) + 1
        for channel_id, count in statistics.channel_message_counts.items():
            key = ids[topics[channel_id]]
            total.channel_message_counts[key] = total.channel_message_counts.get(key, 0) + count
        if statistics.message_count:
            first = total.message_count == 0
            total.message_start_time = statistics.message_start_time if first else min(
                total.message_start_time, statistics.message_start_time)
            total.message_end_time = max(total.message_end_time, statistics.message_end_time)
        for name in ("message_count", "chunk_count", "metadata_count", "attachment_count"):
            setattr(total, name, getattr(total, name) + getattr(statistics, name))
    total.channel_count, total.schema_count = len(ids), max(s.schema_count for s, _ in found)
    return total


def read_custom_data(bag) -> dict[str, str]:
    """The bag's custom data: metadata.yaml's ``custom_data``, else the custom data record of its MCAP files
    (which a cut file keeps); ``{}`` if it has none. Raises NotABag for a path that is not a bag."""
    custom = read_metadata(bag).get("custom_data")
    if isinstance(custom, dict) and custom:
        return {str(k): str(v) for k, v in custom.items()}
    for path in _mcap_files(bag):
        record = _custom_data_record(path, CUSTOM_DATA_RECORD)
        if record is not None:
            return record
    return {}


def _custom_data_record(path: Path, name: str) -> dict[str, str] | None:
    """The Metadata record ``name`` of one MCAP: from the summary's index if the file is finished,
    else by reading the records before the first message (where BagWriter puts it)."""
    from mcap.records import Chunk, DataEnd, Message, Metadata
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as stream:
        try:
            if make_reader(stream).get_summary() is not None:
                stream.seek(0)
                return next((dict(r.metadata) for r in make_reader(stream).iter_metadata() if r.name == name), None)
        except Exception:  # no summary or footer: a cut file, scanned below
            pass
        stream.seek(0)
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Metadata) and record.name == name:
                    return dict(record.metadata)
                if isinstance(record, (Chunk, Message, DataEnd)):
                    break
        except Exception:  # cut inside the first records
            pass
    return None


__all__ = ["BagMessage", "check_finished", "iter_mcap_ros2_messages", "iter_messages", "iter_raw_messages",
           "mcap_statistics", "read_bag", "read_custom_data"]
