"""rosbag2's ``metadata.yaml`` (format version 9, as written by Jazzy): build, write, read; and where a bag's
storage files are.

A bag is a directory (``metadata.yaml`` and the MCAP files it lists in ``relative_file_paths``, one per
split) or, as ``ros2 bag info`` and ``ros2 bag play`` accept it, a lone ``.mcap`` file, whose metadata
comes from its own summary (``mcap_summary``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from uavtrack_tools.bag.mcap_writer import MAGIC
from uavtrack_tools.ros.qos import profiles_from_yaml

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
#: the MCAP Metadata record uavtrack writes its custom data into, first in every file (a cut file keeps it)
CUSTOM_DATA_RECORD = "uavtrack"
#: the MCAP Metadata record rosbag2 writes the bag's metadata into (``serialized_metadata``, ``ROS_DISTRO``)
ROSBAG2_RECORD = "rosbag2"
_SPLIT_INDEX = re.compile(r".+_(\d+)\.mcap$")


@dataclass
class TopicRecord:
    """One recorded topic as metadata.yaml describes it."""

    name: str
    type: str
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0
    serialization_format: str = "cdr"


@dataclass
class FileRecord:
    """One storage file of a bag, as metadata.yaml's ``files`` describes it (times: log time, ns)."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


@dataclass
class BagSummary:
    """What metadata.yaml says about a bag: its topics and its files, in order."""

    topics: list[TopicRecord]
    files: list[FileRecord]
    custom_data: dict | None = None
    storage_identifier: str = "mcap"
    ros_distro: str = ROS_DISTRO

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)

    @property
    def starting_time_ns(self) -> int:
        """The first log time of any file with messages (0 for a bag without messages)."""
        return min((f.starting_time_ns for f in self.files if f.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        ends = [f.starting_time_ns + f.duration_ns for f in self.files if f.message_count]
        return max(ends) - self.starting_time_ns if ends else 0

    def information(self) -> dict:
        """The ``rosbag2_bagfile_information`` mapping, key for key as rosbag2 writes it."""
        return {
            "version": METADATA_VERSION,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": int(self.duration_ns)},
            "starting_time": {"nanoseconds_since_epoch": int(self.starting_time_ns)},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {"topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": list(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                }, "message_count": int(t.message_count)}
                for t in self.topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in self.files],
            "files": [{
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": int(f.starting_time_ns)},
                "duration": {"nanoseconds": int(f.duration_ns)},
                "message_count": int(f.message_count),
            } for f in self.files],
            "custom_data": self.custom_data,
            "ros_distro": self.ros_distro,
        }

    def to_yaml(self) -> str:
        """metadata.yaml's text."""
        return dump_yaml({"rosbag2_bagfile_information": self.information()})


class _MetadataDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """A safe dumper (libyaml's where PyYAML has it: five times faster, the same text) writing multi-line
    strings (custom_data such as a params file) as ``|`` blocks."""


def _represent_str(dumper, value: str):
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_MetadataDumper.add_representer(str, _represent_str)


def dump_yaml(document) -> str:
    return yaml.dump(document, Dumper=_MetadataDumper, default_flow_style=False, sort_keys=False)


def topic_records(information: dict) -> list[TopicRecord]:
    """The topics of a ``rosbag2_bagfile_information`` mapping (any version: before 9 the offered QoS
    profiles are a YAML string)."""
    records = []
    for entry in information.get("topics_with_message_count") or []:
        meta = entry.get("topic_metadata") or {}
        profiles = meta.get("offered_qos_profiles") or []
        records.append(TopicRecord(
            name=meta.get("name", ""), type=meta.get("type", ""),
            offered_qos_profiles=profiles_from_yaml(profiles) if isinstance(profiles, str) else list(profiles),
            type_description_hash=meta.get("type_description_hash") or "",
            message_count=int(entry.get("message_count") or 0),
            serialization_format=meta.get("serialization_format") or "cdr"))
    return records


def write_metadata(bag_dir: Path, summary: BagSummary) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, fsync, rename)."""
    path = Path(bag_dir) / METADATA_FILE
    temporary = path.with_name(f".{METADATA_FILE}.{os.getpid()}.tmp")
    with open(temporary, "w") as handle:
        handle.write(summary.to_yaml())
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    return path


class NotABag(ValueError):
    """The path is not a rosbag2 bag (directory or lone MCAP file) this tool can read."""


def read_metadata_file(bag_dir: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml`` (NotABag with the reason)."""
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        if (bag_dir / "bag" / METADATA_FILE).is_file():  # a run directory of run_system.py
            raise NotABag(f"'{bag_dir}' is not a bag directory (no {METADATA_FILE}); the run's bag is '{bag_dir / 'bag'}'")
        raise NotABag(f"'{bag_dir}' has no {METADATA_FILE}; rebuild it with: uavtrack bag reindex {bag_dir}")
    try:
        document = yaml.safe_load(path.read_text())
        information = document["rosbag2_bagfile_information"]
    except (yaml.YAMLError, TypeError, KeyError) as error:
        raise NotABag(f"{path} is not rosbag2 metadata: {error}") from error
    if not isinstance(information, dict):
        raise NotABag(f"{path} is not rosbag2 metadata: rosbag2_bagfile_information is not a mapping")
    return information


def split_order(paths) -> list[Path]:
    """MCAP files in the order of their split index (``<name>_<N>.mcap``, as rosbag2's reindexer sorts them),
    unnumbered ones after them by name."""
    def key(path: Path):
        match = _SPLIT_INDEX.match(path.name)
        return (0, int(match.group(1)), path.name) if match else (1, 0, path.name)
    return sorted((Path(p) for p in paths), key=key)


def unfinished_files(bag_dir: Path) -> list[Path]:
    """The ``*.mcap`` files of ``bag_dir`` that begin with the MCAP magic but do not end with it (a finished
    file's last bytes), in split order: their writer was stopped, or is still writing, before their summary
    and footer. A file that is not MCAP at all is not one of them (readers name it as such)."""
    unfinished = []
    for path in split_order(Path(bag_dir).glob("*.mcap")):
        with open(path, "rb") as stream:
            head = stream.read(len(MAGIC))
            size = stream.seek(0, 2)
            stream.seek(max(0, size - len(MAGIC)))
            if head == MAGIC and (size < 2 * len(MAGIC) or stream.read() != MAGIC):
                unfinished.append(path)
    return unfinished


def storage_files(bag) -> list[Path]:
    """The bag's storage files in order: a lone file itself; those metadata.yaml lists (NotABag naming one that
    is missing) and after them any unfinished file it does not list that comes after them in split order (the
    one a killed writer was writing: the metadata of a split describes only the files finished); without metadata.yaml, every ``*.mcap`` in the
    directory in split order."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise NotABag(f"bag '{bag}' does not exist")
    try:
        listed = [bag / name for name in read_metadata_file(bag).get("relative_file_paths") or []]
    except NotABag:
        listed = []
    for path in listed:
        if not path.is_file():
            raise NotABag(f"'{path}', listed in {bag / METADATA_FILE}, is missing")
    if not listed:
        return split_order(bag.glob("*.mcap"))
    # only a file after the last listed one can be the split a killed writer was writing; one between them
    # was left out on purpose (a reindex that found it unreadable)
    last = split_order(listed)[-1]
    return listed + [path for path in unfinished_files(bag)
                     if path not in listed and split_order([last, path])[-1] == path]
