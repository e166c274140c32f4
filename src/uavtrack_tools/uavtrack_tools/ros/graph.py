"""Graph queries every tool shares: hidden names, waiting for discovery to settle, waiting for a topic."""

from __future__ import annotations

import os
import time

from uavtrack_tools.ros.session import CommandFailed, RosSession


def is_hidden_name(name: str) -> bool:
    """ROS hides names with a segment starting with ``_``."""
    return any(part.startswith("_") for part in name.split("/") if part)


#: A new participant learns of a running one from that one's periodic announcement: every 1 s
#: with uavtrack's Fast DDS profile (``data/fastdds_profile.xml``), every 3 s with the stock one
#: (measured: up to 2.9 s). Listings wait at least this long, and up to ``--spin-time`` (3 s).
DISCOVERY_MINIMUM = 1.5

#: rmw's name for the owner of an endpoint whose participant's node list has not arrived yet.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def settle(session: RosSession, snapshot, minimum: float, maximum: float, quiet: float = 0.5,
           ready=lambda snap: True):
    """Poll ``snapshot()`` until it is ``ready`` and has not changed for ``quiet`` s (after ``minimum``),
    or ``maximum`` s have passed."""
    start = time.monotonic()
    last, last_change = snapshot(), start
    while not session.stopping:
        now = time.monotonic()
        if now - start >= maximum or (now - start >= minimum and now - last_change >= quiet and ready(last)):
            break
        session.spin_once(0.05)
        current = snapshot()
        if current != last:
            last, last_change = current, time.monotonic()
    return last


def wait_for_topic(session: RosSession, topic: str, timeout: float, need_publisher: bool = False) -> list[str]:
    """The types of ``topic`` once it appears (with a publisher if asked); CommandFailed after ``timeout``."""
    node = session.node
    found: list[str] = []

    def present() -> bool:
        found[:] = dict(node.get_topic_names_and_types()).get(topic, [])
        return bool(found) and (not need_publisher or node.count_publishers(topic) > 0)

    if not session.spin_until(present, timeout):
        if session.stopping:
            raise KeyboardInterrupt
        what = "published" if found else "found"
        raise CommandFailed(f"topic '{topic}' not {what} within {timeout:g} s (ROS_DOMAIN_ID={_domain()})")
    return list(found)


def _domain() -> str:
    return os.environ.get("ROS_DOMAIN_ID", "0")


def absolute_topic(topic: str) -> str:
    return topic if topic.startswith("/") else f"/{topic}"


def owners_known(endpoints) -> bool:
    """True when every endpoint's node is known (its participant's node list has arrived)."""
    return all(endpoint.node_name != UNKNOWN_NODE for endpoint in endpoints)


def endpoint_owners_known(node) -> bool:
    """``owners_known`` for every endpoint of every discovered topic."""
    return all(owners_known(node.get_publishers_info_by_topic(topic) + node.get_subscriptions_info_by_topic(topic))
               for topic, _types in node.get_topic_names_and_types())
