"""The output options file of ``uavtrack bag convert``, read as ``ros2 bag convert -o`` reads it: one
top-level key ``output_bags``, a list of output bags, each a mapping of rosbag2's StorageOptions and
RecordOptions keys.

- Storage: ``uri`` (required), ``storage_id`` (``mcap``, the default), ``max_bagfile_size`` (bytes),
  ``max_bagfile_duration`` (seconds), ``storage_preset_profile``, ``storage_config_uri`` (a storage config
  file, ``storage``), ``start_time_ns`` / ``end_time_ns`` (log time, both kept; -1: no bound), ``custom_data``.
- Selection, as rosbag2's TopicFilter takes a topic: ``all_topics`` (or ``all``), ``topics``,
  ``topic_types``, ``regex`` select; ``exclude_topics``, ``exclude_topic_types``, ``exclude_regex`` (or
  ``exclude``) then leave out; hidden topics (a name part starting with ``_``) only with
  ``include_hidden_topics``. Service event topics (``<service>/_service_event``) are selected by
  ``all_services``, ``services`` or ``regex`` (on the service name) and left out by ``exclude_services``
  and ``exclude_regex``. Names compare with or without their leading ``/``. An output that selects
  nothing is refused (rosbag2 would write an empty bag).
- ``rmw_serialization_format``: empty or ``cdr`` (messages are copied, never re-serialized).
  ``compression_mode`` / ``compression_format``: empty or ``none`` (MCAP compresses its chunks: choose
  it with ``storage_preset_profile`` or ``storage_config_uri``).
- ``RECORDING_ONLY`` keys act on a live recording, and on a conversion neither here nor in rosbag2: they
  are accepted and ignored. Every other key is refused by name.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from uavtrack_tools.bag.storage import BagStorage, StorageError, read_yaml_file, writer_options
from uavtrack_tools.ros.discovery import is_hidden

SERVICE_EVENT_SUFFIX = "/_service_event"
RECORDING_ONLY = ("max_cache_size", "is_discovery_disabled", "topic_polling_interval", "node_prefix",
                  "compression_queue_size", "compression_threads", "compression_threads_priority",
                  "topic_qos_profile_overrides", "include_unpublished_topics", "ignore_leaf_topics",
                  "disable_keyboard_controls", "start_paused", "use_sim_time", "snapshot_mode")
_LISTS = ("topics", "topic_types", "exclude_topics", "exclude_topic_types", "services", "exclude_services")
_FLAGS = ("all_topics", "all", "include_hidden_topics", "all_services")
_PATTERNS = ("regex", "exclude_regex", "exclude")
_STORAGE = ("uri", "storage_id", "max_bagfile_size", "max_bagfile_duration", "storage_preset_profile",
            "storage_config_uri", "start_time_ns", "end_time_ns", "custom_data", "rmw_serialization_format",
            "compression_mode", "compression_format")
KEYS = (*_STORAGE, *_FLAGS, *_LISTS, *_PATTERNS, *RECORDING_ONLY)


class ConvertError(ValueError):
    """The conversion cannot be done as asked (the reason names the key, bag or topic)."""


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


@dataclass(frozen=True)
class TopicSelection:
    """Which topics of the inputs an output bag takes (rosbag2's TopicFilter on a bag's topics)."""

    all_topics: bool = False
    topics: frozenset = frozenset()
    topic_types: frozenset = frozenset()
    regex: re.Pattern | None = None
    exclude_topics: frozenset = frozenset()
    exclude_topic_types: frozenset = frozenset()
    exclude_regex: re.Pattern | None = None
    include_hidden_topics: bool = False
    all_services: bool = False
    services: frozenset = frozenset()
    exclude_services: frozenset = frozenset()

    def selects_anything(self) -> bool:
        return bool(self.all_topics or self.topics or self.topic_types or self.regex or self.all_services
                    or self.services)

    def takes(self, topic: str, type_name: str) -> bool:
        name = _absolute(topic)
        if name.endswith(SERVICE_EVENT_SUFFIX) and "/srv/" in type_name and type_name.endswith("_Event"):
            return self._takes_service(name, name[: -len(SERVICE_EVENT_SUFFIX)])
        chosen = (self.all_topics or name in self.topics or type_name in self.topic_types
                  or (self.regex is not None and self.regex.search(topic) is not None))
        return bool(chosen and name not in self.exclude_topics and type_name not in self.exclude_topic_types
                    and not (self.exclude_regex is not None and self.exclude_regex.search(topic))
                    and (self.include_hidden_topics or not is_hidden(name)))

    def _takes_service(self, event_topic: str, service: str) -> bool:
        chosen = (self.all_services or event_topic in self.services or service in self.services
                  or (self.regex is not None and self.regex.search(service) is not None))
        excluded = event_topic in self.exclude_services or service in self.exclude_services
        return bool(chosen and not excluded and not (self.exclude_regex is not None and self.exclude_regex.search(service)))


@dataclass(frozen=True)
class OutputBag:
    """One output bag of a conversion: where, how stored, which topics, which log times, what custom data."""

    uri: Path
    storage: BagStorage
    selection: TopicSelection
    start_time_ns: int | None = None
    end_time_ns: int | None = None
    custom_data: dict[str, str] | None = None

    def keeps(self, log_time_ns: int) -> bool:
        return ((self.start_time_ns is None or log_time_ns >= self.start_time_ns)
                and (self.end_time_ns is None or log_time_ns <= self.end_time_ns))


def _typed(entry: dict, key: str, kind, where: str, default):
    value = entry.get(key, default)
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConvertError(f"{where}: {key} must be an integer, not {value!r}")
    if kind is bool and not isinstance(value, bool):
        raise ConvertError(f"{where}: {key} must be true or false, not {value!r}")
    if kind is str and not isinstance(value, str):
        raise ConvertError(f"{where}: {key} must be a string, not {value!r}")
    if kind is list and not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
        raise ConvertError(f"{where}: {key} must be a list of names, not {value!r}")
    return value


def _pattern(entry: dict, keys: tuple[str, ...], where: str) -> re.Pattern | None:
    for key in keys:
        text = _typed(entry, key, str, where, "")
        if text:
            try:
                return re.compile(text)
            except re.error as error:
                raise ConvertError(f"{where}: {key} {text!r} is not a regular expression: {error}") from None
    return None


def _selection(entry: dict, where: str) -> TopicSelection:
    names = {key: frozenset(_absolute(n) for n in _typed(entry, key, list, where, []))
             for key in ("topics", "exclude_topics", "services", "exclude_services")}
    types = {key: frozenset(_typed(entry, key, list, where, [])) for key in ("topic_types", "exclude_topic_types")}
    everything = _typed(entry, "all", bool, where, False)
    selection = TopicSelection(
        all_topics=_typed(entry, "all_topics", bool, where, False) or everything, regex=_pattern(entry, ("regex",), where),
        exclude_regex=_pattern(entry, ("exclude_regex", "exclude"), where),
        include_hidden_topics=_typed(entry, "include_hidden_topics", bool, where, False),
        all_services=_typed(entry, "all_services", bool, where, False) or everything, **names, **types)
    if not selection.selects_anything():
        raise ConvertError(f"{where}: selects no topic: give all_topics: true, topics, topic_types or regex "
                           f"(rosbag2 would write an empty bag)")
    return selection


def _storage(entry: dict, where: str) -> BagStorage:
    if _typed(entry, "storage_id", str, where, "mcap") not in ("", "mcap"):
        raise ConvertError(f"{where}: storage_id {entry['storage_id']!r} is not supported: uavtrack writes mcap")
    for key in ("compression_mode", "compression_format"):
        if _typed(entry, key, str, where, "") not in ("", "none"):
            raise ConvertError(f"{where}: {key} {entry[key]!r} is not supported: MCAP compresses its chunks; "
                               f"choose it with storage_preset_profile or storage_config_uri (compression: Zstd)")
    if _typed(entry, "rmw_serialization_format", str, where, "") not in ("", "cdr"):
        raise ConvertError(f"{where}: rmw_serialization_format {entry['rmw_serialization_format']!r} is not "
                           f"supported: messages are copied as cdr")
    duration = entry.get("max_bagfile_duration", 0)
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 <= duration < math.inf:
        raise ConvertError(f"{where}: max_bagfile_duration must be a number of seconds >= 0, not {duration!r}")
    config = _typed(entry, "storage_config_uri", str, where, "")
    try:
        return BagStorage(writer_options(_typed(entry, "storage_preset_profile", str, where, "") or None, config),
                          _typed(entry, "max_bagfile_size", int, where, 0), int(round(duration * 1e9)))
    except StorageError as error:
        raise ConvertError(f"{where}: {error}") from None


def _time_bound(entry: dict, key: str, where: str) -> int | None:
    value = _typed(entry, key, int, where, -1)
    return None if value < 0 else value


def _output_bag(entry, where: str) -> OutputBag:
    if not isinstance(entry, dict):
        raise ConvertError(f"{where}: an output bag is a mapping of options, not {entry!r}")
    unknown = [key for key in entry if key not in KEYS]
    if unknown:
        raise ConvertError(f"{where}: unknown key {unknown[0]!r}; the keys are: {', '.join(KEYS)}")
    uri = _typed(entry, "uri", str, where, "")
    if not uri:
        raise ConvertError(f"{where}: uri (the output bag directory) is required")
    custom = entry.get("custom_data") or None
    if custom is not None and not (isinstance(custom, dict) and all(
            isinstance(k, str) and k and isinstance(v, str) for k, v in custom.items())):
        raise ConvertError(f"{where}: custom_data must map names to strings, not {custom!r}")
    bag = OutputBag(Path(uri), _storage(entry, where), _selection(entry, where), _time_bound(entry, "start_time_ns", where),
                    _time_bound(entry, "end_time_ns", where), custom)
    if bag.start_time_ns is not None and bag.end_time_ns is not None and bag.start_time_ns > bag.end_time_ns:
        raise ConvertError(f"{where}: start_time_ns {bag.start_time_ns} is after end_time_ns {bag.end_time_ns}")
    return bag


def load_output_options(path) -> list[OutputBag]:
    """The output bags of an output options file; ConvertError names what is wrong."""
    path = Path(path)
    document = read_yaml_file(path, "output options file", ConvertError)
    if not isinstance(document, dict) or list(document) != ["output_bags"]:
        keys = list(document) if isinstance(document, dict) else document
        raise ConvertError(f"output options file '{path}' must have the one top-level key 'output_bags', not {keys!r}")
    entries = document["output_bags"]
    if not isinstance(entries, list) or not entries:
        raise ConvertError(f"output options file '{path}': output_bags must be a non-empty list of output bags")
    bags = [_output_bag(entry, f"{path}: output_bags[{i}]") for i, entry in enumerate(entries)]
    uris = [bag.uri.resolve() for bag in bags]
    for i, uri in enumerate(uris):
        if uri in uris[:i]:
            raise ConvertError(f"{path}: output_bags[{i}] writes to '{bags[i].uri}' as an earlier output bag does")
    return bags
