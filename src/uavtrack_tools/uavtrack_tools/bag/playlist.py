"""What ``uavtrack bag play`` will publish, checked before anything is published.

``load_playlist`` reads a bag's metadata (its metadata.yaml, or a lone MCAP file's summary: topics,
types, ``offered_qos_profiles``, start time), checks that every file is finished, keeps the topics
asked for, loads each type's Python class and chooses each topic's offer (``qos.playback_offer``).
Every problem (not a bag, an unfinished or corrupt file, a topic the bag does not have, a type that
cannot be loaded, a malformed QoS profile) is a ``PlayError`` naming it, raised before a single
publisher exists.

Timing, as rosbag2's player: a message logged at ``t`` is published ``(t - origin) / rate``
seconds after playback starts, where ``origin`` is the bag's start plus ``--start-offset``;
the played clock reads ``origin + elapsed * rate``. A lockstep run's bag is logged in
simulated time (one step per ``dt``), so rate 1 replays one step per ``dt`` of wall time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_tools.bag.mcap_summary import read_metadata
from uavtrack_tools.bag.metadata import NotABag, topic_records
from uavtrack_tools.bag.reader import check_finished
from uavtrack_tools.ros.msgdefs import UnknownMessageType, message_class
from uavtrack_tools.ros.qos import BadQosProfile, playback_offer, profile_from_dict

NS_PER_S = 1_000_000_000


class PlayError(NotABag):
    """The bag cannot be played as asked (the reason names the topic, type or file)."""


@dataclass
class PlayTopic:
    """One topic to publish: name, type, its message class and the QoS profile to offer."""

    name: str
    type: str
    msg_class: type
    offer: dict
    qos: object
    message_count: int
    type_description_hash: str = ""
    warning: str | None = None


@dataclass
class Playlist:
    """The topics to play and the bag's time range (log time, ns)."""

    bag_dir: Path
    topics: list[PlayTopic]
    start_ns: int
    duration_ns: int
    skipped: list[str] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)

    def topic(self, name: str) -> PlayTopic:
        return next(t for t in self.topics if t.name == name)


def wall_offset_s(log_time_ns: int, origin_ns: int, rate: float) -> float:
    """Seconds after the start of playback at which a message logged at ``log_time_ns`` is published."""
    return max(0, log_time_ns - origin_ns) / NS_PER_S / rate


def bag_time_ns(origin_ns: int, elapsed_s: float, rate: float) -> int:
    """The played clock ``elapsed_s`` wall seconds after the start of playback."""
    return origin_ns + int(round(elapsed_s * rate * NS_PER_S))


def _check_finished(bag) -> None:
    try:
        check_finished(bag)
    except NotABag as error:
        raise PlayError(str(error)) from None


def _offer(topic: str, profiles: list[dict]):
    offer, warning = playback_offer(profiles)
    try:
        return offer, profile_from_dict(offer), warning
    except BadQosProfile as error:
        raise PlayError(f"topic '{topic}': its recorded QoS is malformed ({error})") from None


def load_playlist(bag_dir, topics: list[str] | None = None, exclude: tuple[str, ...] = ()) -> Playlist:
    """The checked playlist of ``bag_dir``: ``topics`` (None: all) minus ``exclude``."""
    bag_dir = Path(bag_dir)
    info = read_metadata(bag_dir)   # NotABag with the reason
    _check_finished(bag_dir)
    recorded = {record.name: record for record in topic_records(info) if record.name}
    if topics is not None:
        wanted = [t if t in recorded else t if t.startswith("/") else f"/{t}" for t in topics]
        missing = [t for t in wanted if t not in recorded]
        if missing:
            raise PlayError(f"topic '{missing[0]}' is not in bag '{bag_dir}'; its topics are: "
                            f"{', '.join(sorted(recorded)) or '(none)'}")
    else:
        wanted = list(recorded)
    playlist = Playlist(bag_dir, [], int(info["starting_time"]["nanoseconds_since_epoch"]),
                        int(info["duration"]["nanoseconds"]))
    for name in dict.fromkeys(wanted):
        if name in exclude:
            playlist.skipped.append(name)
            continue
        record = recorded[name]
        if record.serialization_format != "cdr":
            raise PlayError(f"topic '{name}' is serialized as '{record.serialization_format}'; only cdr is played")
        try:
            msg_class = message_class(record.type)
        except UnknownMessageType as error:
            raise PlayError(f"cannot play topic '{name}': its type's definition cannot be loaded ({error}); "
                            f"leave it out with --topics") from None
        offer, qos, warning = _offer(name, record.offered_qos_profiles)
        playlist.topics.append(PlayTopic(name, record.type, msg_class, offer, qos, record.message_count,
                                         record.type_description_hash, warning))
    return playlist
