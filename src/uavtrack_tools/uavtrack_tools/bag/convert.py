"""``uavtrack bag convert``: input bags rewritten into output bags, as ``ros2 bag convert`` (rosbag2's
``bag_rewrite``) does: merge, filter by topic and time, split again, recompress.

Every input (a bag directory or a lone MCAP file, every file finished) is read in log-time order and the
inputs are merged by log time (ties: the earlier input first). Each message goes to every output bag
(``convert_options.OutputBag``) that takes its topic and keeps its log time, with its bytes, log time and
publish time unchanged. An output topic has its input's type, serialization format, schema (copied from
the input's file: the type need not be installed), type hash, and the offered QoS profiles of every input
that has the topic, as rosbag2 gathers them (in version 9's named form, ``mcap_summary.named_profiles``). A topic with different
types in two inputs is refused when an output takes it. The custom data of the inputs is kept, the output
options' ``custom_data`` laid over it; a key two inputs give different values is refused unless the
options set it.

Nothing is half-written: each output is written into a temporary directory beside its ``uri``, renamed
to it once finished; on any error every temporary directory is removed and no output exists.
"""

from __future__ import annotations

import heapq
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_tools.bag.convert_options import ConvertError, OutputBag
from uavtrack_tools.bag.mcap_summary import read_file_summary
from uavtrack_tools.bag.metadata import BagSummary, NotABag, storage_files
from uavtrack_tools.bag.reader import iter_raw_messages, read_custom_data
from uavtrack_tools.bag.writer import BagWriter


@dataclass
class InputTopic:
    """A topic of the inputs: its type, serialization, schema, type hash and every input's offers."""

    name: str
    type: str
    serialization_format: str
    schema: tuple[str, bytes] | None
    type_description_hash: str = ""
    offered_qos_profiles: list[dict] = field(default_factory=list)
    conflict: str = ""


def input_topics(inputs: list[Path]) -> dict[str, InputTopic]:
    """Every topic of the inputs, from their files' summaries (NotABag naming a file that is not finished)."""
    topics: dict[str, InputTopic] = {}
    for bag in inputs:
        seen_here: set[str] = set()
        for path in storage_files(bag):
            summary = read_file_summary(path, bag)
            for record in summary.topics:
                topic = topics.get(record.name)
                if topic is None:
                    topic = topics[record.name] = InputTopic(record.name, record.type, record.serialization_format,
                                                             summary.schemas.get(record.type),
                                                             record.type_description_hash)
                elif topic.type != record.type and not topic.conflict:
                    topic.conflict = f"it is {topic.type} in one input and {record.type} in '{bag}'"
                if record.name not in seen_here:   # each input's offers once, though every split file repeats them
                    topic.offered_qos_profiles += record.offered_qos_profiles
                    seen_here.add(record.name)
    return topics


def _custom_data(inputs: list[Path], output: OutputBag) -> dict[str, str] | None:
    merged: dict[str, str] = {}
    own = output.custom_data or {}
    for bag in inputs:
        for key, value in read_custom_data(bag).items():
            if key in merged and merged[key] != value and key not in own:
                raise ConvertError(f"custom data '{key}' differs between the inputs; set it in the output bag "
                                   f"'{output.uri}' (custom_data)")
            merged.setdefault(key, value)
    merged.update(own)
    return merged or None


def _check_paths(inputs: list[Path], outputs: list[OutputBag]) -> None:
    if not inputs or not outputs:
        raise ConvertError("a conversion needs at least one input bag and one output bag")
    for bag in inputs:
        if not bag.exists():
            raise NotABag(f"input bag '{bag}' does not exist")
    for output in outputs:
        if output.uri.exists():
            raise ConvertError(f"output bag '{output.uri}' already exists; choose a new uri")


def _routes(topics: dict[str, InputTopic], outputs: list[OutputBag]) -> dict[str, list[int]]:
    """Topic -> the outputs that take it (ConvertError for a taken topic whose types disagree)."""
    routes: dict[str, list[int]] = {}
    for index, output in enumerate(outputs):
        for topic in topics.values():
            if output.selection.takes(topic.name, topic.type):
                if topic.conflict:
                    raise ConvertError(f"topic '{topic.name}': {topic.conflict}; leave it out of '{output.uri}' "
                                       f"with exclude_topics")
                routes.setdefault(topic.name, []).append(index)
    return routes


def _open_writers(outputs, customs, topics, routes, temporaries) -> list[BagWriter]:
    writers = []
    for index, output in enumerate(outputs):
        temporary = output.uri.parent / f".{output.uri.name}.convert-{os.getpid()}"
        temporaries.append(temporary)
        writer = BagWriter(temporary, output.storage, customs[index], stem=output.uri.name)
        writers.append(writer)
        for name, taken_by in routes.items():
            if index in taken_by:
                topic = topics[name]
                writer.add_topic(name, topic.type, topic.offered_qos_profiles, topic.type_description_hash,
                                 topic.serialization_format, topic.schema or ("", b""))
    return writers


def convert_bags(inputs, outputs: list[OutputBag]) -> list[BagSummary]:
    """Write every output bag from the inputs; their summaries, in the order of ``outputs``."""
    inputs = [Path(bag) for bag in inputs]
    _check_paths(inputs, outputs)
    topics = input_topics(inputs)
    routes = _routes(topics, outputs)
    customs = [_custom_data(inputs, output) for output in outputs]   # NotABag for an input without metadata
    temporaries: list[Path] = []
    try:
        writers = _open_writers(outputs, customs, topics, routes, temporaries)
        streams = [iter_raw_messages(bag, topics=list(routes)) for bag in inputs]
        for message in heapq.merge(*streams, key=lambda m: m.log_time_ns):
            for index in routes.get(message.topic, ()):
                if outputs[index].keeps(message.log_time_ns):
                    writers[index].write(message.topic, message.message, message.log_time_ns, message.publish_time_ns)
        summaries = [writer.close() for writer in writers]
        for temporary, output in zip(temporaries, outputs):
            os.rename(temporary, output.uri)
        return summaries
    except BaseException:
        for temporary in temporaries:
            shutil.rmtree(temporary, ignore_errors=True)
        raise
