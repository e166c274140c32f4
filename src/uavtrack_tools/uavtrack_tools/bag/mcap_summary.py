"""What one MCAP file says about itself, read from its summary as rosbag2's MCAP plugin reads it
(``get_metadata``): its topics (the channels, each with its schema's name, the ``offered_qos_profiles`` and
``topic_type_hash`` of its metadata and its count in the statistics), its time range, its custom data (the
``uavtrack`` record, else the ``rosbag2`` record's), and its schemas, which a conversion copies.

A file that does not start with the MCAP magic is ``NotAnMcap``; one that does but has no summary (a
recording cut off) is ``UnfinishedMcap``; either message names the file.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import yaml
from mcap.reader import make_reader

from uavtrack_tools.bag.mcap_writer import MAGIC
from uavtrack_tools.bag.metadata import (
    CUSTOM_DATA_RECORD,
    METADATA_FILE,
    ROSBAG2_RECORD,
    BagSummary,
    FileRecord,
    NotABag,
    TopicRecord,
    read_metadata_file,
)
from uavtrack_tools.ros.qos import BadQosProfile, profile_from_dict, profile_to_dict, profiles_from_yaml


class NotAnMcap(NotABag):
    """The file is not an MCAP file at all."""


class UnfinishedMcap(NotABag):
    """The file is an MCAP file without a summary: its recording was cut off."""


def directory_hint(path: Path) -> str:
    """How to make a lone MCAP file a bag directory that ``uavtrack bag reindex`` can repair."""
    path = Path(path)
    if (path.parent / METADATA_FILE).is_file():
        return f"uavtrack bag reindex {path.parent}"
    return f"mkdir {path.stem} && mv {path} {path.stem}/ && uavtrack bag reindex {path.stem}"


def check_magic(path: Path) -> None:
    """NotAnMcap unless ``path`` starts with the MCAP magic."""
    try:
        with open(path, "rb") as stream:
            start = stream.read(len(MAGIC))
    except OSError as error:
        raise NotABag(f"'{path}' cannot be read: {error.strerror}") from None
    if start != MAGIC:
        raise NotAnMcap(f"'{path}' is not an MCAP file (it does not start with the MCAP magic)")


def unfinished(path: Path, bag: Path) -> UnfinishedMcap:
    """The error for a cut-off file of ``bag`` (a directory, or the lone file itself), with how to repair it."""
    repair = directory_hint(path) if Path(bag).is_file() else f"uavtrack bag reindex {bag}"
    return UnfinishedMcap(f"'{path}' is not finished (no MCAP summary: the recording was cut off); "
                          f"repair it with: {repair}")


@dataclass
class FileSummary:
    """One MCAP file's topics (with counts), schemas (type -> (encoding, data)), time range and custom data."""

    path: Path
    topics: list[TopicRecord]
    schemas: dict[str, tuple[str, bytes]]
    record: FileRecord
    custom_data: dict[str, str] | None
    ros_distro: str


def _rosbag2_record(metadata: dict) -> tuple[dict, str]:
    """(custom data, ROS distro) of a ``rosbag2`` record; its serialized metadata is rosbag2's mapping, or, in
    bags of older uavtrack versions, the whole metadata.yaml document."""
    try:
        document = yaml.safe_load(metadata.get("serialized_metadata") or "") or {}
    except yaml.YAMLError:
        document = {}
    if isinstance(document, dict):
        document = document.get("rosbag2_bagfile_information", document)
    if not isinstance(document, dict):
        document = {}
    custom = document.get("custom_data")
    return (dict(custom) if isinstance(custom, dict) else {}), metadata.get("ROS_DISTRO") or document.get(
        "ros_distro") or ""


def named_profiles(profiles: list) -> list:
    """Offered QoS profiles in version 9's form (policy names; older files store the rmw numbers); a profile
    that names no known policy is kept as it is."""
    named = []
    for profile in profiles:
        try:
            named.append(profile_to_dict(profile_from_dict(profile)))
        except BadQosProfile:
            named.append(profile)
    return named


def _counts(reader, summary) -> dict[int, int]:
    """Messages per channel: the statistics, or, in a file written without them, counted."""
    if summary.statistics is not None:
        return dict(summary.statistics.channel_message_counts)
    counts: dict[int, int] = {}
    for _, channel, _ in reader.iter_messages(log_time_order=False):
        counts[channel.id] = counts.get(channel.id, 0) + 1
    return counts


def _time_range(reader, summary) -> tuple[int, int, int]:
    """(count, first log time, last log time) of the file's messages."""
    if summary.statistics is not None:
        stats = summary.statistics
        return stats.message_count, stats.message_start_time, stats.message_end_time
    times = [message.log_time for _, _, message in reader.iter_messages(log_time_order=False)]
    return len(times), min(times, default=0), max(times, default=0)


def read_file_summary(path, bag=None) -> FileSummary:
    """The summary of one finished MCAP file of ``bag`` (default: the file itself)."""
    path = Path(path)
    check_magic(path)
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        try:
            summary = reader.get_summary()
        except Exception:  # no footer or magic at the end: a cut file
            summary = None
        if summary is None:
            raise unfinished(path, path if bag is None else bag)
        counts, (count, first, last) = _counts(reader, summary), _time_range(reader, summary)
        records = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    topics: dict[str, TopicRecord] = {}
    schemas = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        type_name = schema.name if schema is not None else ""
        if schema is not None:
            schemas.setdefault(type_name, (schema.encoding, schema.data))
        if channel.topic in topics:  # several channels of one topic: one topic, their counts added
            topics[channel.topic].message_count += counts.get(channel.id, 0)
            continue
        topics[channel.topic] = TopicRecord(
            name=channel.topic, type=type_name,
            offered_qos_profiles=named_profiles(profiles_from_yaml(channel.metadata.get("offered_qos_profiles", ""))),
            type_description_hash=channel.metadata.get("topic_type_hash", ""),
            message_count=counts.get(channel.id, 0), serialization_format=channel.message_encoding)
    custom, distro = _rosbag2_record(records.get(ROSBAG2_RECORD, {}))
    custom = records.get(CUSTOM_DATA_RECORD) or custom
    return FileSummary(path, list(topics.values()), schemas, FileRecord(path.name, first if count else 0, last - first if count else 0,
                                                          count), custom or None, distro)


def bag_summary(files: list[FileSummary]) -> BagSummary:
    """The metadata of a bag of these files, in order, as rosbag2's reindexer gathers it: a topic's count is
    the files' sum, its type, QoS and type hash the last file's that has them; the custom data and ROS distro
    those of the last file that has them."""
    topics: dict[str, TopicRecord] = {}
    for summary in files:
        for record in summary.topics:
            known = topics.get(record.name)
            if known is None:
                topics[record.name] = replace(record, offered_qos_profiles=list(record.offered_qos_profiles))
                continue
            known.message_count += record.message_count
            known.type = record.type or known.type
            known.offered_qos_profiles = list(record.offered_qos_profiles) or known.offered_qos_profiles
            known.type_description_hash = record.type_description_hash or known.type_description_hash
    custom = next((f.custom_data for f in reversed(files) if f.custom_data), None)
    distro = next((f.ros_distro for f in reversed(files) if f.ros_distro), "")
    return BagSummary(list(topics.values()), [f.record for f in files], custom, ros_distro=distro)


def lone_file_summary(path) -> BagSummary:
    """The metadata of a lone MCAP file, as ``ros2 bag info FILE`` shows it."""
    return bag_summary([read_file_summary(path)])


def read_metadata(bag) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory, or of a lone MCAP file (from its summary)."""
    bag = Path(bag)
    if not bag.exists():
        raise NotABag(f"bag '{bag}' does not exist")
    if bag.is_dir():
        return read_metadata_file(bag)
    return lone_file_summary(bag).information()
