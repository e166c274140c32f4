"""QoS in rosbag2's conventions: the offered-profile YAML, the request adapted to offers, and
the offer a player makes from the recorded offers.

rosbag2 (metadata version 9, Jazzy) writes each offered profile as a mapping with policy
names as strings (``reliable``, ``transient_local``...) and durations as ``{sec, nsec}``,
``RMW_DURATION_INFINITE`` being ``{sec: 9223372036, nsec: 854775807}``. Older bags store the
policies as their rmw integers; both are read.
"""

from __future__ import annotations

import yaml

INFINITE_NS = 9223372036854775807
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown", 5: "best_available"}


def _duration(duration) -> dict:
    nanoseconds = duration.nanoseconds
    if nanoseconds >= INFINITE_NS or nanoseconds < 0:
        return {"sec": 9223372036, "nsec": 854775807}
    return {"sec": nanoseconds // 1_000_000_000, "nsec": nanoseconds % 1_000_000_000}


def profile_to_dict(qos) -> dict:
    """An rclpy QoSProfile as the mapping rosbag2 stores for one offered profile."""
    return {
        "history": _HISTORY.get(int(qos.history), "unknown"),
        "depth": int(qos.depth),
        "reliability": _RELIABILITY.get(int(qos.reliability), "unknown"),
        "durability": _DURABILITY.get(int(qos.durability), "unknown"),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": _LIVELINESS.get(int(qos.liveliness), "unknown"),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def profiles_to_yaml(profiles: list[dict]) -> str:
    """The YAML string of a list of offered profiles (MCAP channel metadata form)."""
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False)


def profiles_from_yaml(text: str) -> list[dict]:
    """Inverse of ``profiles_to_yaml``; an empty string means no profiles."""
    if not text or not text.strip():
        return []
    loaded = yaml.safe_load(text)
    return loaded if isinstance(loaded, list) else []


def adapted_subscription_qos(publisher_profiles, depth: int | None = 1000):
    """A subscription QoS that matches every publisher, as rosbag2 chooses it.

    Reliable only if all publishers are reliable, transient_local only if all are (so
    latched messages are delivered). History keep_last(``depth``); ``depth=None`` asks
    for keep_all when reliable, so a slow reader applies back-pressure instead of
    overwriting its queue (what a lossless recorder needs).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = list(publisher_profiles)
    all_reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    all_latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    reliable = all_reliable or not profiles
    keep_all = depth is None and reliable
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        depth=1000 if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if all_latched else DurabilityPolicy.VOLATILE,
    )


class BadQosProfile(ValueError):
    """A recorded offered profile that names no known policy value."""


def _policy(table: dict[int, str], value, what: str) -> int:
    if isinstance(value, bool):
        raise BadQosProfile(f"{what}: {value!r} is not a QoS policy")
    if isinstance(value, int) and value in table:
        return value
    for number, name in table.items():
        if name == value:
            return number
    raise BadQosProfile(f"{what}: {value!r} is not one of {sorted(table.values())}")


def _duration_from(value, what: str):
    from rclpy.duration import Duration

    if value is None:
        return Duration(nanoseconds=0)
    try:
        nanoseconds = int(value["sec"]) * 1_000_000_000 + int(value["nsec"])
    except (TypeError, KeyError, ValueError):
        raise BadQosProfile(f"{what}: {value!r} is not a {{sec, nsec}} duration") from None
    return Duration(nanoseconds=min(nanoseconds, INFINITE_NS))


def profile_from_dict(profile: dict):
    """Inverse of ``profile_to_dict``: the rclpy QoSProfile of one recorded offer (BadQosProfile if malformed).

    A missing duration is 'unspecified' (0, rmw's default)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    if not isinstance(profile, dict):
        raise BadQosProfile(f"an offered QoS profile must be a mapping, not {profile!r}")
    history = HistoryPolicy(_policy(_HISTORY, profile.get("history", "keep_last"), "history"))
    depth = profile.get("depth", 10)
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise BadQosProfile(f"depth: {depth!r} is not a non-negative integer")
    qos = QoSProfile(
        history=history,
        depth=depth if history != HistoryPolicy.KEEP_ALL else max(depth, 1),
        reliability=ReliabilityPolicy(_policy(_RELIABILITY, profile.get("reliability", "reliable"), "reliability")),
        durability=DurabilityPolicy(_policy(_DURABILITY, profile.get("durability", "volatile"), "durability")),
        liveliness=LivelinessPolicy(_policy(_LIVELINESS, profile.get("liveliness", "system_default"), "liveliness")),
        avoid_ros_namespace_conventions=bool(profile.get("avoid_ros_namespace_conventions", False)),
    )
    for name in ("deadline", "lifespan", "liveliness_lease_duration"):
        setattr(qos, name, _duration_from(profile.get(name), name))
    return qos


#: The recorded offers carry no history: DDS does not announce a writer's history, so every
#: discovered offer says ``history: unknown, depth: 0``. rosbag2's player then offers keep_last 10;
#: here keep_last 1000, so a reliable subscriber up to 1000 messages behind a fast replay loses
#: none (a keep_last writer drops unacknowledged samples once its history is full), and a
#: transient-local topic serves a late subscriber (a viewer, ``topic echo``) that many.
PLAYBACK_DEPTH = 1000

#: what a player offers for a topic whose recorded offers are missing or disagree (rosbag2's
#: default offer: reliable, volatile; with the depth above)
DEFAULT_PLAYBACK_OFFER = {"history": "keep_last", "depth": PLAYBACK_DEPTH, "reliability": "reliable",
                          "durability": "volatile"}

_COMPATIBILITY_KEYS = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")


def playback_offer(profiles: list[dict]) -> tuple[dict, str | None]:
    """The profile a player offers for a topic recorded with offers ``profiles``, and a warning or None.

    As rosbag2's player: when every recorded publisher offered the same compatibility policies
    (reliability, durability, deadline, liveliness and its lease; history and lifespan do not
    matter for matching), the first offer is replayed; otherwise the default offer, with a
    warning. A history that was not recorded (``unknown``, depth 0) becomes keep_last
    ``PLAYBACK_DEPTH``; a recorded one is kept."""
    if not profiles:
        return dict(DEFAULT_PLAYBACK_OFFER), "no recorded QoS; offering reliable, volatile"
    first = profiles[0]
    if not all(all(p.get(key) == first.get(key) for key in _COMPATIBILITY_KEYS) for p in profiles[1:]):
        return dict(DEFAULT_PLAYBACK_OFFER), (f"its {len(profiles)} recorded publishers offered different QoS; "
                                              f"offering reliable, volatile")
    offer = dict(first)
    history = offer.get("history")
    if history in (None, "unknown", "system_default", 0, 3) or (history in ("keep_last", 1) and not offer.get("depth")):
        offer.update(history="keep_last", depth=PLAYBACK_DEPTH)
    return offer, None
