"""QoS in rosbag2's conventions: the offered-profile YAML and the request adapted to offers.

rosbag2 (metadata version 9, Jazzy) writes each offered profile as a mapping with policy
names as strings (``reliable``, ``transient_local``...) and durations as ``{sec, nsec}``,
``RMW_DURATION_INFINITE`` being ``{sec: 9223372036, nsec: 854775807}``.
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
