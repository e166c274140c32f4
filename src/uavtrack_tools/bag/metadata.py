"""rosbag2's ``metadata.yaml`` (format version 9, as written by Jazzy): build, write, read."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"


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
class BagSummary:
    """What metadata.yaml says about a bag of one storage file."""

    file_name: str
    topics: list[TopicRecord]
    starting_time_ns: int = 0
    duration_ns: int = 0
    storage_identifier: str = "mcap"
    custom_data: dict | None = None

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)

    def to_dict(self) -> dict:
        """The document rosbag2 writes, key for key."""
        return {"rosbag2_bagfile_information": {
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
            "relative_file_paths": [self.file_name],
            "files": [{
                "path": self.file_name,
                "starting_time": {"nanoseconds_since_epoch": int(self.starting_time_ns)},
                "duration": {"nanoseconds": int(self.duration_ns)},
                "message_count": self.message_count,
            }],
            "custom_data": self.custom_data,
            "ros_distro": ROS_DISTRO,
        }}

    def to_yaml(self) -> str:
        return yaml.dump(self.to_dict(), Dumper=_MetadataDumper, default_flow_style=False, sort_keys=False)


class _MetadataDumper(yaml.SafeDumper):
    """SafeDumper writing multi-line strings (custom_data such as a params file) as ``|`` blocks."""


def _represent_str(dumper: yaml.SafeDumper, value: str):
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_MetadataDumper.add_representer(str, _represent_str)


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
    """The path is not a rosbag2 bag directory this tool can read."""


def read_metadata(bag_dir: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory."""
    bag_dir = Path(bag_dir)
    if not bag_dir.exists():
        raise NotABag(f"bag directory '{bag_dir}' does not exist")
    if not bag_dir.is_dir():
        raise NotABag(f"'{bag_dir}' is not a directory (a rosbag2 bag is a directory)")
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        if (bag_dir / "bag" / METADATA_FILE).is_file():  # a run directory of run_system.py
            raise NotABag(f"'{bag_dir}' is not a bag directory (no {METADATA_FILE}); the run's bag is '{bag_dir / 'bag'}'")
        raise NotABag(f"'{bag_dir}' has no {METADATA_FILE}; rebuild it with: uavtrack bag reindex {bag_dir}")
    try:
        document = yaml.safe_load(path.read_text())
        return document["rosbag2_bagfile_information"]
    except (yaml.YAMLError, TypeError, KeyError) as error:
        raise NotABag(f"{path} is not rosbag2 metadata: {error}") from error


def storage_files(bag_dir: Path) -> list[Path]:
    """The bag's storage files: those metadata.yaml lists, else every ``*.mcap`` in it."""
    bag_dir = Path(bag_dir)
    try:
        listed = [bag_dir / name for name in read_metadata(bag_dir).get("relative_file_paths") or []]
    except NotABag:
        listed = []
    existing = [p for p in listed if p.is_file()]
    return existing or sorted(bag_dir.glob("*.mcap"))
