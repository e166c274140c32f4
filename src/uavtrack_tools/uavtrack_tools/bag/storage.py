"""How a bag is stored: the MCAP writer's options, as rosbag2_storage_mcap reads them, and rosbag2's split limits.

A storage config file (``--storage-config-file``) is a YAML mapping with the keys of mcap's
``McapWriterOptions`` that rosbag2_storage_mcap documents (``chunkSize``, ``compression``,
``compressionLevel``, ``noChunking``, ``noChunkCRC``, ...); a preset (``--storage-preset-profile``) is a
named set of them. Options are laid on in rosbag2's order: uavtrack's defaults, then the preset, then
the file. uavtrack's defaults compress (zstd, default level, 1 MiB chunks, chunk and summary CRCs);
rosbag2's plugin writes uncompressed chunks by default. The summary records (schemas, channels,
statistics, chunk and metadata indexes) are always written: ``info``, ``play`` and ``reindex`` read
them, so the keys that drop them are refused when true. uavtrack writes no attachments, so
``noAttachmentCRC`` and ``noAttachmentIndex`` are accepted and change nothing.

A bag is split into ``<name>_0.mcap``, ``<name>_1.mcap``, ... once the current file has reached
``max_bagfile_size`` bytes or spans more than ``max_bagfile_duration`` (0: no limit), as rosbag2 splits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

COMPRESSIONS = {"None": "none", "Lz4": "lz4", "Zstd": "zstd"}
LEVELS = {"Fastest": "fastest", "Fast": "fast", "Default": "default", "Slow": "slow", "Slowest": "slowest"}
#: the smallest split size rosbag2_storage_mcap accepts (``get_minimum_split_file_size``)
MIN_SPLIT_SIZE = 1024


class StorageError(ValueError):
    """A storage option, preset or config file that cannot be used (the reason names it)."""


@dataclass(frozen=True)
class McapWriterOptions:
    """What the MCAP writer does; each field is one rosbag2 storage config key (``_FLAGS``, ``_VALUES``)."""

    chunking: bool = True
    chunk_size: int = 1024 * 1024
    compression: str = "zstd"          # "none" | "lz4" | "zstd"
    compression_level: str = "default"  # "fastest" | "fast" | "default" | "slow" | "slowest"
    force_compression: bool = False
    chunk_crc: bool = True
    data_crc: bool = False
    summary_crc: bool = True
    message_index: bool = True
    summary_offsets: bool = True


#: boolean config keys: key -> (field, the field is the key's negation)
_FLAGS = {
    "noChunking": ("chunking", True), "noChunkCRC": ("chunk_crc", True), "enableDataCRC": ("data_crc", False),
    "noSummaryCRC": ("summary_crc", True), "noMessageIndex": ("message_index", True),
    "forceCompression": ("force_compression", False), "noSummaryOffsets": ("summary_offsets", True),
}
#: valued config keys: key -> field
_VALUES = {"chunkSize": "chunk_size", "compression": "compression", "compressionLevel": "compression_level"}
_NO_ATTACHMENTS = ("noAttachmentCRC", "noAttachmentIndex")
_SUMMARY_KEYS = ("noSummary", "noChunkIndex", "noStatistics", "noRepeatedSchemas", "noRepeatedChannels",
                 "noMetadataIndex")
CONFIG_KEYS = (*_FLAGS, *_VALUES, *_NO_ATTACHMENTS, *_SUMMARY_KEYS)

#: rosbag2_storage_mcap's presets, in config-file keys. zstd_small's chunk CRCs are named: rosbag2's
#: README promises them, but its plugin leaves its own default (no chunk CRC) in place for that preset
PRESETS = {
    "none": {},
    "fastwrite": {"noChunking": True, "noSummaryCRC": True},
    "zstd_fast": {"compression": "Zstd", "compressionLevel": "Fastest", "noChunkCRC": True},
    "zstd_small": {"compression": "Zstd", "compressionLevel": "Slowest", "chunkSize": 4 * 1024 * 1024,
                   "noChunkCRC": False},
}


def _value(key: str, value, where: str):
    """One valued key's field value, checked."""
    if key == "chunkSize":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise StorageError(f"{where}: chunkSize must be a positive integer (bytes), not {value!r}")
        return value
    names = COMPRESSIONS if key == "compression" else LEVELS
    if value not in names:
        raise StorageError(f"{where}: {key} must be one of {', '.join(names)}, not {value!r}")
    return names[value]


def apply_config(options: McapWriterOptions, config: dict, where: str) -> McapWriterOptions:
    """``options`` with the storage config mapping ``config`` laid on; StorageError names a bad key."""
    if not isinstance(config, dict):
        raise StorageError(f"{where}: a storage config is a mapping of keys, not {type(config).__name__}")
    changes = {}
    for key, value in config.items():
        if key in _FLAGS or key in _NO_ATTACHMENTS or key in _SUMMARY_KEYS:
            if not isinstance(value, bool):
                raise StorageError(f"{where}: {key} must be true or false, not {value!r}")
            if key in _SUMMARY_KEYS and value:
                raise StorageError(f"{where}: {key}: true is not supported: uavtrack always writes the summary "
                                   f"records, which bag info, play and reindex read")
            if key in _FLAGS:
                name, negated = _FLAGS[key]
                changes[name] = value != negated
        elif key in _VALUES:
            changes[_VALUES[key]] = _value(key, value, where)
        else:
            raise StorageError(f"{where}: unknown storage config key {key!r}; the keys are: {', '.join(CONFIG_KEYS)}")
    return replace(options, **changes)


def read_yaml_file(path, what: str, error: type[Exception]):
    """The YAML document of the file ``path``; ``error`` naming it as ``what`` if it cannot be read or parsed."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise error(f"{what} '{path}' cannot be read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise error(f"{what} '{path}' is not YAML: {exc}") from None


def load_config_file(path) -> dict:
    """The mapping of a storage config file (empty file: no keys); StorageError if it cannot be read."""
    document = read_yaml_file(path, "storage config file", StorageError)
    return {} if document is None else document


def writer_options(preset: str | None = None, config_file=None) -> McapWriterOptions:
    """The writer options of a preset (None: uavtrack's defaults) and a config file laid on it."""
    options = McapWriterOptions()
    if preset:
        if preset not in PRESETS:
            raise StorageError(f"unknown storage preset profile {preset!r}; the presets are: {', '.join(PRESETS)}")
        options = apply_config(options, PRESETS[preset], f"preset {preset}")
    if config_file:
        options = apply_config(options, load_config_file(config_file), f"storage config file '{config_file}'")
    return options


@dataclass(frozen=True)
class BagStorage:
    """The writer options and the split limits of one bag (0: no limit)."""

    writer: McapWriterOptions = McapWriterOptions()
    max_bagfile_size: int = 0
    max_bagfile_duration_ns: int = 0

    def __post_init__(self):
        size = self.max_bagfile_size
        if isinstance(size, bool) or not isinstance(size, int) or size < 0 or 0 < size < MIN_SPLIT_SIZE:
            raise StorageError(f"the maximum bag file size must be 0 (no split) or at least {MIN_SPLIT_SIZE} "
                               f"bytes, not {size!r}")
        if not isinstance(self.max_bagfile_duration_ns, int) or self.max_bagfile_duration_ns < 0:
            raise StorageError(f"the maximum bag file duration must be at least 0 seconds, not "
                               f"{self.max_bagfile_duration_ns!r} ns")


#: uavtrack's defaults: zstd chunks at the default level, no split
DEFAULT_STORAGE = BagStorage()


def bag_storage(preset: str | None = None, config_file=None, max_bagfile_size: int = 0,
                max_bagfile_duration_s: float = 0.0) -> BagStorage:
    """The storage of ``uavtrack bag record`` / ``run_system.py``'s options (StorageError names a bad one)."""
    if not 0 <= max_bagfile_duration_s < math.inf:
        raise StorageError(f"the maximum bag file duration must be at least 0 seconds, not {max_bagfile_duration_s}")
    return BagStorage(writer_options(preset, config_file), max_bagfile_size, int(round(max_bagfile_duration_s * 1e9)))



def add_storage_arguments(parser, short: bool = True) -> None:
    """The storage options of ``uavtrack bag record`` and ``run_system.py``, named as ``ros2 bag record``'s
    (``short``: also ``-b`` and ``-d``, as ros2 bag record has them)."""
    from uavtrack_tools.argtypes import nonnegative_float, nonnegative_int

    size, duration = (["-b"], ["-d"]) if short else ([], [])
    parser.add_argument(*size, "--max-bag-size", type=nonnegative_int, default=0, metavar="BYTES",
                        help=f"split the bag into a new file once the current one has this many bytes (0: no "
                             f"split; at least {MIN_SPLIT_SIZE})")
    parser.add_argument(*duration, "--max-bag-duration", type=nonnegative_float, default=0.0, metavar="S",
                        help="split the bag into a new file once the current one spans more than S seconds of "
                             "log time (0: no split)")
    parser.add_argument("--storage-preset-profile", choices=list(PRESETS), default=None,
                        help="rosbag2's MCAP writer presets: fastwrite (no chunking, no summary CRC), zstd_fast "
                             "(zstd at its fastest level, no chunk CRC), zstd_small (4 MiB chunks, zstd at its "
                             "slowest level, chunk CRCs); default: zstd chunks at the default level")
    parser.add_argument("--storage-config-file", metavar="FILE", default=None,
                        help="YAML file of MCAP writer options (chunkSize, compression, compressionLevel, "
                             "noChunking, noChunkCRC, ...), laid over the preset")


def storage_from_arguments(args) -> BagStorage:
    """The storage the options of ``add_storage_arguments`` ask for (StorageError names a bad one)."""
    return bag_storage(args.storage_preset_profile, args.storage_config_file, args.max_bag_size,
                       args.max_bag_duration)
