"""One MCAP file, written record by record with ``storage.McapWriterOptions``.

The ``mcap`` package's Writer sets no compression level and ties the chunk CRCs to the summary CRC,
both of which rosbag2's presets set apart. This writer lays out the ``mcap`` package's own records
(``mcap.records``) the way mcap's C++ writer, which rosbag2_storage_mcap uses, lays them out:

- schemas and channels go into the chunk in progress (without chunking: straight into the data section);
- a message record is packed in one ``struct`` call into the chunk's ``bytearray`` and its index entry
  appended to an ``array`` per channel: the records ``mcap.records.Message`` and ``MessageIndex`` would
  write, byte for byte, without a Python object and a dozen calls per message;
- a chunk is closed once its uncompressed records reach ``chunk_size``, or on ``flush()``; it is stored
  uncompressed when it is under 1 KiB or compression saves less than 2%, unless ``force_compression``;
  its message indexes follow it; metadata records go between chunks;
- ``finish()`` writes DataEnd, the summary (schemas, channels, statistics, chunk and metadata indexes,
  summary offsets), the footer and the magic.

Compression levels are the numbers mcap's C++ writer gives each name (``ZSTD_LEVELS``, ``LZ4_LEVELS``).
``size`` counts the bytes handed to the file, the chunk in progress not included: what rosbag2
compares with its split size.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from uavtrack_tools.bag.storage import DEFAULT_STORAGE, McapWriterOptions

MAGIC = b"\x89MCAP0\r\n"
ZSTD_LEVELS = {"fastest": -5, "fast": -3, "default": 1, "slow": 5, "slowest": 19}
LZ4_LEVELS = {"fastest": -1, "fast": 0, "default": 9, "slow": 10, "slowest": 12}
_MIN_COMPRESSED_CHUNK = 1024
_MIN_COMPRESSION_RATIO = 1.02
#: a Message record's opcode, length, channel id, sequence, log and publish time (then the data)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = _MESSAGE_HEAD.size - 9
#: a MessageIndex record's opcode, length, channel id and byte length of its (log time, offset) pairs
_INDEX_HEAD = struct.Struct("<BQHI")
_LITTLE_ENDIAN = sys.byteorder == "little"


def chunk_compressor(options: McapWriterOptions):
    """``(name in the Chunk record, bytes -> bytes)`` of the options' compression; ``("", None)`` for none."""
    if options.compression == "zstd":
        return "zstd", zstandard.ZstdCompressor(level=ZSTD_LEVELS[options.compression_level]).compress
    if options.compression == "lz4":
        level = LZ4_LEVELS[options.compression_level]
        return "lz4", lambda data: lz4.frame.compress(data, compression_level=level)
    return "", None


def _index_record(channel_id: int, index: array) -> bytes:
    """The MessageIndex record of one channel: its (log time, offset) pairs as little-endian uint64."""
    if not _LITTLE_ENDIAN:
        index = array("Q", index)
        index.byteswap()
    entries = index.tobytes()
    return _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(entries), channel_id, len(entries)) + entries


class McapFileWriter:
    """Writes one MCAP file into the binary ``stream``: ``start``, registrations and messages, ``finish``."""

    def __init__(self, stream, options: McapWriterOptions = DEFAULT_STORAGE.writer):
        self.options = options
        self.size = 0
        self._stream = stream
        self._out = RecordBuilder()
        self._chunk = bytearray() if options.chunking else None
        self._chunk_index: dict[int, array] = {}      # channel id -> log time, offset, log time, offset, ...
        self._chunk_start = self._chunk_end = -1      # the chunk's message time span (-1: no message yet)
        self._compression, self._compress = chunk_compressor(options)
        self._data_crc = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self.statistics = Statistics(attachment_count=0, channel_count=0, channel_message_counts={}, chunk_count=0,
                                     message_count=0, metadata_count=0, message_start_time=0, message_end_time=0,
                                     schema_count=0)

    def _emit(self, data: bytes) -> None:
        """Hand bytes of the data section to the file."""
        if self.options.data_crc:
            self._data_crc = zlib.crc32(data, self._data_crc)
        self._stream.write(data)
        self.size += len(data)

    def _emit_records(self) -> None:
        self._emit(self._out.end())

    def start(self, profile: str, library: str) -> None:
        self._emit(MAGIC)
        Header(profile, library).write(self._out)
        self._emit_records()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self.statistics.schema_count += 1
        self._write_definition(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata))
        self._channels.append(channel)
        self.statistics.channel_count += 1
        self._write_definition(channel)
        return channel.id

    def _write_definition(self, record) -> None:
        record.write(self._out)
        if self._chunk is not None:
            self._chunk += self._out.end()
        else:
            self._emit_records()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        stats = self.statistics
        if stats.message_count == 0:
            stats.message_start_time = stats.message_end_time = log_time
        elif log_time < stats.message_start_time:
            stats.message_start_time = log_time
        elif log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.message_count += 1
        counts = stats.channel_message_counts
        counts[channel_id] = counts.get(channel_id, 0) + 1
        head = _MESSAGE_HEAD.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time,
                                  publish_time)
        chunk = self._chunk
        if chunk is None:
            self._emit(head + data)
            return
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = array("Q")
        index.append(log_time)
        index.append(len(chunk))
        chunk += head
        chunk += data
        if self._chunk_start < 0:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        if len(chunk) >= self.options.chunk_size:
            self._close_chunk()

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        record = Metadata(name=name, metadata=dict(metadata))
        record.write(self._out)
        length = self._out.count
        self._metadata_indexes.append(MetadataIndex(offset=self.size, length=length, name=name))
        self.statistics.metadata_count += 1
        self._emit_records()

    def _close_chunk(self) -> None:
        """Write the chunk in progress and its message indexes (a chunk without messages waits for one)."""
        if self._chunk is None or self._chunk_start < 0:
            return
        uncompressed = bytes(self._chunk)
        self._chunk = bytearray()
        compression, data = "", uncompressed
        if self._compress is not None and (self.options.force_compression or len(uncompressed) >= _MIN_COMPRESSED_CHUNK):
            compressed = self._compress(uncompressed)
            if self.options.force_compression or len(uncompressed) >= _MIN_COMPRESSION_RATIO * len(compressed):
                compression, data = self._compression, compressed
        start, end = self._chunk_start, self._chunk_end
        offset = self.size
        Chunk(compression=compression, data=data, message_start_time=start, message_end_time=end,
              uncompressed_crc=zlib.crc32(uncompressed) if self.options.chunk_crc else 0,
              uncompressed_size=len(uncompressed)).write(self._out)
        chunk_length = self._out.count
        self._emit_records()
        offsets = {}
        if self.options.message_index:
            for channel_id, index in self._chunk_index.items():
                offsets[channel_id] = self.size + self._out.count
                self._out.write(_index_record(channel_id, index))
        index_length = self._out.count
        self._emit_records()
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=offset, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=index_length, compression=compression,
            compressed_size=len(data), uncompressed_size=len(uncompressed)))
        self.statistics.chunk_count += 1
        self._chunk_index = {}
        self._chunk_start = self._chunk_end = -1

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written to the operating system."""
        self._close_chunk()
        self._stream.flush()

    def _summary(self, summary_start: int) -> tuple[bytes, int]:
        """The summary section and the offset of its summary offsets (0: none)."""
        builder, groups = RecordBuilder(), []
        for opcode, records in ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                                (Opcode.STATISTICS, [self.statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                                (Opcode.METADATA_INDEX, self._metadata_indexes)):
            if records:
                group_start = builder.count
                for record in records:
                    record.write(builder)
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                            group_length=builder.count - group_start))
        offsets_start = 0
        if self.options.summary_offsets:
            offsets_start = summary_start + builder.count
            for group in groups:
                group.write(builder)
        return builder.end(), offsets_start

    def finish(self) -> None:
        """Close the last chunk, write the summary, footer and magic, and flush (the stream stays open)."""
        self._close_chunk()
        DataEnd(data_section_crc=self._data_crc).write(self._out)
        self._emit_records()
        summary_start = self.size
        summary, offsets_start = self._summary(summary_start)
        summary_start = summary_start if summary else 0
        crc = 0
        if self.options.summary_crc:
            footer_prefix = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offsets_start)
            crc = zlib.crc32(footer_prefix, zlib.crc32(summary))
        self._stream.write(summary)
        Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc).write(self._out)
        self._stream.write(self._out.end() + MAGIC)
        self._stream.flush()
