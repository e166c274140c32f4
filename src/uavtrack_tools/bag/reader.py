"""Read bags back: raw CDR records, rclpy-decoded messages, or mcap_ros2-decoded messages."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from mcap.reader import make_reader

from .metadata import NotABag, storage_files
from .msgdefs import message_class


@dataclass
class BagMessage:
    """One message of a bag; ``message`` is raw CDR bytes or a decoded message object."""

    topic: str
    type: str
    message: Any
    log_time_ns: int
    publish_time_ns: int


def _mcap_files(bag_dir) -> list[Path]:
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise NotABag(f"bag directory '{bag_dir}' does not exist")
    files = storage_files(bag_dir)
    if not files:
        raise NotABag(f"'{bag_dir}' contains no .mcap file")
    return files


def iter_raw_messages(bag_dir, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages in log-time order with ``message`` as CDR bytes (needs a finished MCAP)."""
    wanted = None if topics is None else list(topics)
    for path in _mcap_files(bag_dir):
        with open(path, "rb") as stream:
            for schema, channel, message in make_reader(stream).iter_messages(topics=wanted):
                yield BagMessage(channel.topic, schema.name if schema else "", message.data,
                                 message.log_time, message.publish_time)


def iter_messages(bag_dir, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages decoded by ``rclpy.serialization.deserialize_message`` into installed classes."""
    from rclpy.serialization import deserialize_message

    classes: dict[str, type] = {}
    for raw in iter_raw_messages(bag_dir, topics):
        cls = classes.get(raw.type) or classes.setdefault(raw.type, message_class(raw.type))
        raw.message = deserialize_message(raw.message, cls)
        yield raw


def iter_mcap_ros2_messages(bag_dir, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages decoded by mcap_ros2 from the schemas stored in the file (no ROS install needed)."""
    from mcap_ros2.decoder import DecoderFactory

    wanted = None if topics is None else list(topics)
    for path in _mcap_files(bag_dir):
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages(topics=wanted):
                yield BagMessage(channel.topic, schema.name, decoded, message.log_time, message.publish_time)


def read_bag(bag_dir, topics: Iterable[str] | None = None, decoder: str = "rclpy") -> list[BagMessage]:
    """All messages of a bag; ``decoder`` is ``rclpy``, ``mcap`` (mcap_ros2) or ``raw``."""
    readers = {"rclpy": iter_messages, "mcap": iter_mcap_ros2_messages, "raw": iter_raw_messages}
    if decoder not in readers:
        raise ValueError(f"decoder must be one of {sorted(readers)}, not {decoder!r}")
    return list(readers[decoder](bag_dir, topics))


def mcap_statistics(bag_dir):
    """The Statistics record of the bag's (finished) MCAP file, or None if it has no summary."""
    with open(_mcap_files(bag_dir)[0], "rb") as stream:
        summary = make_reader(stream).get_summary()
        return None if summary is None else summary.statistics
