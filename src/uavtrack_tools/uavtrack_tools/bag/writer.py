"""A rosbag2-layout bag directory, written message by message: ``<name>_0.mcap`` and, with a split limit
(``storage.BagStorage``), ``<name>_1.mcap``, ... each a finished MCAP file (profile ``ros2``), and
``metadata.yaml`` listing them.

A split happens, as in rosbag2, before the first message that finds the current file already at
``max_bagfile_size`` bytes, or more than ``max_bagfile_duration`` later than the file's first message: the
file is finished (``rosbag2`` Metadata record, summary, footer) and the next one starts with every schema
and channel registered again. Chunks are closed when they reach the chunk size or when ``flush()`` is
called (the recorder does so every ``flush_period``), so a killed writer loses only the chunk in progress.
``metadata.yaml`` is written as rosbag2 writes it: at each split, describing the files finished so far with
their counts, and at ``close()``, describing every file; always atomically. So no metadata ever describes a
file still being written, and a bag whose writer was killed is one with an unfinished file on disk
(``bag info`` says so; ``reindex`` rebuilds the metadata from the files).

A full file system stops the writer (``stopped``: ``"no space left on device"``): what is on disk stays as
a killed writer leaves it (its complete chunks recoverable with ``reindex``), nothing more is written, and
``close()`` writes neither footer nor metadata (there is no room for them, and a bag that looks closed
must be one). Its counts (``summary()``, what ``close()`` returns) are then those of the messages in the
bag: the finished files' and, of the file the disk filled, those of its complete chunks on disk
(``reindex.readable_messages``, what reindex keeps), not those dropped.

``custom_data`` (string keys and values, e.g. the scenario a run was recorded with) goes into
metadata.yaml's rosbag2 ``custom_data`` field and into an MCAP Metadata record named
``CUSTOM_DATA_RECORD``, written right after the header of every file so that even a cut file keeps it.
"""

from __future__ import annotations

import errno
import os
import threading
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from uavtrack_tools.bag.mcap_writer import McapFileWriter
from uavtrack_tools.bag.metadata import (
    CUSTOM_DATA_RECORD,
    ROS_DISTRO,
    ROSBAG2_RECORD,
    BagSummary,
    FileRecord,
    TopicRecord,
    dump_yaml,
    write_metadata,
)
from uavtrack_tools.bag.storage import DEFAULT_STORAGE, BagStorage
from uavtrack_tools.ros.msgdefs import full_type_name, schema_text
from uavtrack_tools.ros.qos import profiles_to_yaml

__all__ = ["CUSTOM_DATA_RECORD", "BagExists", "BagWriter"]


def _library_string() -> str:
    def known(package: str) -> str:
        try:
            return version(package)
        except PackageNotFoundError:
            return "unknown"
    return f"uavtrack-bag {known('uavtrack')}; mcap-python {known('mcap')}"


def _checked_custom_data(custom_data) -> dict[str, str]:
    """``custom_data`` as a plain dict of strings (rosbag2's map<string, string>), or ValueError."""
    if custom_data is None:
        return {}
    if not isinstance(custom_data, dict):
        raise ValueError(f"custom_data must be a dict of strings, not {type(custom_data).__name__}")
    for key, value in custom_data.items():
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise ValueError(f"custom_data entries must be non-empty string keys with string values; "
                             f"got {key!r}: {type(value).__name__}")
    return dict(custom_data)


class BagExists(FileExistsError):
    """The output directory exists and is not empty."""


class _Channel:
    """A registered topic: how to register it in each new file, and its id in the current one."""

    __slots__ = ("type_name", "encoding", "metadata", "schema", "id")

    def __init__(self, type_name: str, encoding: str, metadata: dict, schema: tuple[str, bytes]):
        self.type_name, self.encoding, self.metadata, self.schema, self.id = type_name, encoding, metadata, schema, 0


class SpaceGuard:
    """An MCAP file's stream that stops at a full file system: the first write or flush that meets ENOSPC
    (or EDQUOT) sets ``full`` and drops what it could not write, and every later one is dropped too; what
    reached the file before stays (its complete chunks are what ``reindex`` recovers). Any other error is
    raised."""

    def __init__(self, raw):
        self.raw, self.full = raw, False

    def fail(self, error: OSError) -> None:
        if error.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise error
        self.full = True

    def write(self, data) -> int:
        if not self.full:
            try:
                return self.raw.write(data)
            except OSError as error:
                self.fail(error)
        return len(data)

    def flush(self) -> None:
        if not self.full:
            try:
                self.raw.flush()
            except OSError as error:
                self.fail(error)

    def close(self) -> None:
        try:
            self.raw.close()
        except OSError as error:
            self.fail(error)


class BagWriter:
    """Writes serialized (CDR) messages of named topics into ``<dir>/<stem>_<k>.mcap`` (stem: the directory's
    name, as rosbag2 names them; a conversion writing into a temporary directory names the final one)."""

    def __init__(self, bag_dir, storage: BagStorage = DEFAULT_STORAGE, custom_data: dict[str, str] | None = None,
                 stem: str | None = None):
        self.bag_dir = Path(bag_dir)
        self.storage = storage
        self.custom_data = _checked_custom_data(custom_data)
        if self.bag_dir.exists() and (not self.bag_dir.is_dir() or any(self.bag_dir.iterdir())):
            raise BagExists(f"output '{self.bag_dir}' already exists; choose a new bag directory")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.stem = stem or self.bag_dir.name
        self._lock = threading.Lock()
        self._library = _library_string()
        self._channels: dict[str, _Channel] = {}
        self._topics: dict[str, TopicRecord] = {}
        self._sequence: dict[str, int] = {}
        self._files: list[FileRecord] = []
        self._file_last_ns = 0
        self._finished_counts: dict[str, int] = {}    # topic -> its messages in the finished files
        self.closed = False
        #: why the writer stopped before it was closed (None: it did not)
        self.stopped: str | None = None
        self._open_file()

    @property
    def topics(self) -> dict[str, TopicRecord]:
        return self._topics

    @property
    def path(self) -> Path:
        """The MCAP file being written."""
        return self.bag_dir / self._files[-1].path

    def _open_file(self) -> None:
        """Start ``<stem>_<k>.mcap``: header, custom data, a ``rosbag2`` record with the ROS distro (a cut file
        keeps it; rosbag2 writes its metadata there too, which here only the record at the end of each file
        holds: growing with every file, it would make small split files ever fuller), and every schema and
        channel registered so far."""
        self._files.append(FileRecord(f"{self.stem}_{len(self._files)}.mcap"))
        self._stream = SpaceGuard(open(self.path, "wb"))
        self._mcap = McapFileWriter(self._stream, self.storage.writer)
        self._mcap.start(profile="ros2", library=self._library)
        if self.custom_data:
            self._mcap.add_metadata(CUSTOM_DATA_RECORD, dict(self.custom_data))
        self._mcap.add_metadata(ROSBAG2_RECORD, {"ROS_DISTRO": ROS_DISTRO, "serialized_metadata": ""})
        self._schema_ids: dict[str, int] = {}
        for topic, channel in self._channels.items():
            self._register(topic, channel)
        self._mcap.flush()


    def _register(self, topic: str, channel: _Channel) -> None:
        """The topic's schema (once per type) and channel in the current file."""
        if channel.type_name not in self._schema_ids:
            encoding, data = channel.schema
            self._schema_ids[channel.type_name] = self._mcap.register_schema(channel.type_name, encoding, data)
        channel.id = self._mcap.register_channel(topic, channel.encoding, self._schema_ids[channel.type_name],
                                                 channel.metadata)

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict] | None = None,
                  type_description_hash: str = "", serialization_format: str = "cdr",
                  schema: tuple[str, bytes] | None = None) -> None:
        """Register a topic: its schema ``(encoding, data)`` (default: ros2msg from the installed .msg files)
        and its channel with its QoS offers and type hash."""
        type_name = full_type_name(type_name) if schema is None else type_name
        profiles = list(offered_qos_profiles or [])
        with self._lock:
            if name in self._channels:
                return
            known = next((c.schema for c in self._channels.values() if c.type_name == type_name), None)
            schema = schema or known or ("ros2msg", schema_text(type_name).encode())
            metadata = {"offered_qos_profiles": profiles_to_yaml(profiles)}
            if type_description_hash:
                metadata["topic_type_hash"] = type_description_hash
            channel = self._channels[name] = _Channel(type_name, serialization_format, metadata, schema)
            self._register(name, channel)
            self._topics[name] = TopicRecord(name, type_name, profiles, type_description_hash,
                                             serialization_format=serialization_format)
            self._sequence[name] = 0

    def _stop_if_full(self) -> bool:
        """Stop writing for good once the file system was found full (``SpaceGuard.full``), the counts made
        those of the messages on disk (``_count_what_is_on_disk``); whether it was."""
        if self._stream.full and self.stopped is None:
            self.stopped, self.closed = os.strerror(errno.ENOSPC).lower(), True
            self._stream.close()
            self._count_what_is_on_disk()
        return self.stopped is not None

    def _count_what_is_on_disk(self) -> None:
        """Every topic's count: its messages in the finished files and in the complete records of the file
        the disk filled; that file's count and time range the same."""
        from uavtrack_tools.bag.reindex import readable_messages

        readable = readable_messages(self.path)
        for name, record in self._topics.items():
            record.message_count = self._finished_counts.get(name, 0) + readable.counts.get(name, 0)
        current = self._files[-1]
        current.message_count = sum(readable.counts.values())
        current.starting_time_ns, current.duration_ns = readable.start_ns, readable.end_ns - readable.start_ns

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized message of a registered topic (to a new file if the current one is full)."""
        self.write_batch(((topic, data, log_time_ns, publish_time_ns),))

    def write_batch(self, messages) -> None:
        """Append ``(topic, data, log_time_ns, publish_time_ns or None)`` of registered topics, in order, under
        one lock: what ``write`` of each would write, a split checked before every message."""
        with self._lock:
            if self.closed:
                return
            split = bool(self.storage.max_bagfile_size or self.storage.max_bagfile_duration_ns)
            current = self._files[-1]
            add, channels, topics, sequences = self._mcap.add_message, self._channels, self._topics, self._sequence
            for topic, data, log_time_ns, publish_time_ns in messages:
                if split and current.message_count and self._full(current, log_time_ns):
                    current.duration_ns = self._file_last_ns - current.starting_time_ns
                    self._split()
                    current, add = self._files[-1], self._mcap.add_message
                sequence = sequences[topic]
                add(channels[topic].id, log_time_ns, data, log_time_ns if publish_time_ns is None else publish_time_ns,
                    sequence & 0xFFFFFFFF)
                sequences[topic] = sequence + 1
                topics[topic].message_count += 1
                if current.message_count == 0:
                    current.starting_time_ns = self._file_last_ns = log_time_ns
                elif log_time_ns < current.starting_time_ns:
                    current.starting_time_ns = log_time_ns
                elif log_time_ns > self._file_last_ns:
                    self._file_last_ns = log_time_ns
                current.message_count += 1
            current.duration_ns = self._file_last_ns - current.starting_time_ns

    def _full(self, current: FileRecord, log_time_ns: int) -> bool:
        limit_size, limit_ns = self.storage.max_bagfile_size, self.storage.max_bagfile_duration_ns
        return bool((limit_size and self._mcap.size >= limit_size)
                    or (limit_ns and log_time_ns - current.starting_time_ns > limit_ns))

    def _split(self) -> None:
        """Finish the current file, describe the finished files in metadata.yaml, start the next one."""
        self._finish_file()
        if self._stop_if_full():
            return
        finished = self._summary_locked()
        self._finished_counts = {name: record.message_count for name, record in self._topics.items()}
        self._open_file()
        try:
            write_metadata(self.bag_dir, finished)
        except OSError as error:
            self._stream.fail(error)
            self._stop_if_full()

    def _finish_file(self) -> None:
        """The current file's ``rosbag2`` record (the bag's metadata so far, as rosbag2 stores it), summary and
        footer."""
        information = self._summary_locked().information()
        self._mcap.add_metadata(ROSBAG2_RECORD, {"ROS_DISTRO": ROS_DISTRO, "serialized_metadata": dump_yaml(information)})
        self._mcap.finish()
        self._stream.close()

    def flush(self) -> None:
        """Close the chunk in progress and push it to the OS (survives a kill of this process)."""
        with self._lock:
            if not self.closed:
                self._mcap.flush()
                self._stop_if_full()

    def _summary_locked(self) -> BagSummary:
        """The bag's summary: every topic and file with its counts so far."""
        topics = [TopicRecord(t.name, t.type, t.offered_qos_profiles, t.type_description_hash, t.message_count,
                              t.serialization_format) for t in self._topics.values()]
        files = [FileRecord(f.path, f.starting_time_ns, f.duration_ns, f.message_count) for f in self._files]
        return BagSummary(topics, files, dict(self.custom_data) if self.custom_data else None)

    def summary(self) -> BagSummary:
        with self._lock:
            return self._summary_locked()

    def close(self) -> BagSummary:
        """Finish the last MCAP file, then write metadata.yaml; idempotent."""
        with self._lock:
            summary = self._summary_locked()
            if self.closed:
                return summary
            self._finish_file()
            if self._stop_if_full():
                return self._summary_locked()       # the messages on disk
            self.closed = True
        write_metadata(self.bag_dir, summary)
        return summary
