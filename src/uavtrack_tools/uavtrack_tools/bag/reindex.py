"""Rebuild a bag directory's ``metadata.yaml`` from its MCAP files, repairing the files a crash cut off, as
``ros2 bag reindex`` (rosbag2's reindexer) does for a bag of one file or many.

The files are the directory's ``*.mcap`` in split order (``<name>_<N>.mcap`` by N). A finished file gives
its summary. A file cut off (no summary or footer: a killed recorder leaves its current file so) is read
from its start: every schema, channel, metadata record and complete chunk (without chunking: complete
message) up to the cut is copied into a new, finished MCAP that replaces it, the cut original kept as
``<name>.truncated``; what follows the last complete record (the chunk in progress) is dropped, and
reported. A file that is not MCAP, or whose header is unreadable, is left out of metadata.yaml and
reported; the other files are still indexed. metadata.yaml then lists every indexed file in order with
its time range and count (``mcap_summary.bag_summary``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from uavtrack_tools.bag.mcap_summary import (
    FileSummary,
    NotAnMcap,
    bag_summary,
    check_magic,
    directory_hint,
    read_file_summary,
)
from uavtrack_tools.bag.mcap_writer import McapFileWriter
from uavtrack_tools.bag.metadata import BagSummary, NotABag, split_order, write_metadata


@dataclass
class FileReport:
    """What reindexing did with one file: indexed as it was, rebuilt from its complete records, or left out."""

    path: Path
    summary: FileSummary | None
    rebuilt: bool = False
    truncated_copy: Path | None = None
    kept_end: int = 0
    dropped_bytes: int = 0
    kept_chunks: int = 0
    kept_messages: int = 0
    problem: str = ""

    def describe(self) -> str:
        """One line for the user; empty for a file indexed as it was."""
        if self.summary is None:
            return f"{self.path.name}: left out of metadata.yaml: {self.problem}"
        if not self.rebuilt:
            return ""
        kept = (f"{self.kept_chunks} complete chunks ({self.kept_messages} messages)" if self.kept_chunks
                else f"{self.kept_messages} complete messages")
        return (f"{self.path.name}: cut off ({self.problem}); rebuilt with the {kept} of its first {self.kept_end} "
                f"bytes, dropped the last {self.dropped_bytes} bytes; the cut original is kept as "
                f"'{self.truncated_copy.name}'")


@dataclass
class ReindexResult:
    """The metadata written and what was done with each file."""

    summary: BagSummary
    files: list[FileReport]

    @property
    def rebuilt(self) -> bool:
        return any(report.rebuilt for report in self.files)

    @property
    def left_out(self) -> list[FileReport]:
        return [report for report in self.files if report.summary is None]


class _Cut(Exception):
    """A read that reaches past the end of the file: the record in progress was cut off."""


class _WholeReads:
    """A binary file whose reads come back whole or raise ``_Cut`` (``StreamReader`` would take a short read
    of a cut record as the record)."""

    def __init__(self, stream):
        self._stream = stream

    def read(self, size: int) -> bytes:
        data = self._stream.read(size)
        if not data and size:
            raise _Cut(f"the file ends at byte {self._stream.tell()}, without a footer")
        if len(data) < size:
            raise _Cut(f"a record is cut off by the end of the file at byte {self._stream.tell()}")
        return data


class _Copy:
    """Copies records of a cut file into a new file, with new schema and channel ids."""

    def __init__(self, writer: McapFileWriter, report: FileReport):
        self.writer, self.report = writer, report
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}

    def record(self, record) -> None:
        writer = self.writer
        if isinstance(record, Schema) and record.id not in self.schemas:
            self.schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel) and record.id not in self.channels:
            self.channels[record.id] = writer.register_channel(record.topic, record.message_encoding,
                                                               self.schemas.get(record.schema_id, 0),
                                                               dict(record.metadata))
        elif isinstance(record, Message) and record.channel_id in self.channels:
            writer.add_message(self.channels[record.channel_id], record.log_time, record.data, record.publish_time,
                               record.sequence)
            self.report.kept_messages += 1
        elif isinstance(record, Metadata):
            writer.add_metadata(record.name, dict(record.metadata))


def _complete_records(source, report: FileReport):
    """The records of ``source`` up to its cut, in order, a chunk's broken up (the chunk whole, or nothing of
    it); ``report`` says how far they went (``kept_end``, ``kept_chunks``) and why they stopped (``problem``)."""
    try:
        for record in StreamReader(_WholeReads(source), emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                yield from breakup_chunk(record, validate_crc=True)
                report.kept_chunks += 1
            elif isinstance(record, (DataEnd, Footer)):
                report.problem = "its summary is unreadable"
                return
            else:
                yield record
            report.kept_end = source.tell()
    except Exception as error:   # the cut: a record past the end, a chunk or CRC that does not check out
        report.problem = str(error) or type(error).__name__


def _copy_complete_records(source, sink, report: FileReport) -> None:
    """Copy every complete record of ``source`` into ``sink`` as a finished MCAP; ``report`` says how far."""
    copy = _Copy(McapFileWriter(sink), report)
    started = False
    for record in _complete_records(source, report):
        if isinstance(record, Header):
            copy.writer.start(record.profile, record.library)
            started = True
        else:
            copy.record(record)
    if not started:
        raise NotAnMcap(f"its MCAP header is unreadable ({report.problem})")
    copy.writer.finish()


@dataclass
class Readable:
    """What a reader gets back of an MCAP file cut off: messages per topic and their log time range (ns;
    0, 0 without any)."""

    counts: dict[str, int]
    start_ns: int = 0
    end_ns: int = 0


def readable_messages(path: Path) -> Readable:
    """The messages of the cut MCAP file ``path`` that ``reindex`` keeps (those of its complete records),
    counted per topic, without changing the file."""
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    start = end = None
    with open(path, "rb") as source:
        for record in _complete_records(source, FileReport(path, None)):
            if isinstance(record, Channel):
                topics.setdefault(record.id, record.topic)
            elif isinstance(record, Message) and record.channel_id in topics:
                topic = topics[record.channel_id]
                counts[topic] = counts.get(topic, 0) + 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = record.log_time if end is None else max(end, record.log_time)
    return Readable(counts, start or 0, end or 0)


def _rebuild(path: Path) -> FileReport:
    """Replace the cut file ``path`` with a finished MCAP of its complete records."""
    report = FileReport(path, None, rebuilt=True)
    temporary = path.with_name(f".{path.name}.reindex.tmp")
    try:
        with open(path, "rb") as source, open(temporary, "wb") as sink:
            _copy_complete_records(source, sink, report)
            sink.flush()
            os.fsync(sink.fileno())
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    report.dropped_bytes = path.stat().st_size - report.kept_end
    report.truncated_copy = path.with_name(path.name + ".truncated")
    if not report.truncated_copy.exists():
        os.link(path, report.truncated_copy)
    os.replace(temporary, path)
    report.summary = read_file_summary(path)
    return report


def _reindex_file(path: Path) -> FileReport:
    try:
        check_magic(path)
    except NotABag as error:
        return FileReport(path, None, problem=str(error))
    try:
        return FileReport(path, read_file_summary(path))
    except Exception:  # no summary, or one that cannot be read: the file was cut off
        pass
    try:
        return _rebuild(path)
    except NotAnMcap as error:
        return FileReport(path, None, problem=str(error))


def reindex_bag(bag_dir) -> ReindexResult:
    """Make every file of ``bag_dir`` readable and its metadata.yaml exact; returns what was done."""
    bag_dir = Path(bag_dir)
    if bag_dir.is_file():
        raise NotABag(f"'{bag_dir}' is a file; a rosbag2 bag is a directory (its MCAP files and metadata.yaml). "
                      f"To make one: {directory_hint(bag_dir)}")
    if not bag_dir.is_dir():
        raise NotABag(f"bag directory '{bag_dir}' does not exist")
    files = split_order(bag_dir.glob("*.mcap"))
    if not files:
        raise NotABag(f"'{bag_dir}' contains no .mcap file to reindex")
    reports = [_reindex_file(path) for path in files]
    indexed = [report.summary for report in reports if report.summary is not None]
    if not indexed:
        raise NotABag(f"no file of '{bag_dir}' can be read: " + "; ".join(r.describe() for r in reports))
    summary = bag_summary(indexed)
    write_metadata(bag_dir, summary)
    return ReindexResult(summary, reports)
