"""Graph queries behind ``uavtrack topic list|info|type|find`` and ``uavtrack node list``."""

from __future__ import annotations

from uavtrack_tools.ros.graph import (
    DISCOVERY_MINIMUM,
    endpoint_owners_known,
    is_hidden_name,
    owners_known,
    settle,
    wait_for_topic,
)
from uavtrack_tools.ros.session import RosSession


def settled_topics(session: RosSession, include_hidden: bool, spin_time: float) -> list[tuple[str, tuple]]:
    """The graph's topics and their types once discovery has settled (at most ``spin_time`` s)."""
    node = session.node
    topics = settle(session, lambda: sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types()),
                    minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time)
    return [(name, types) for name, types in topics if include_hidden or not is_hidden_name(name)]


def topic_list(session: RosSession, show_types: bool, include_hidden: bool, spin_time: float) -> list[str]:
    return [f"{name} [{', '.join(types)}]" if show_types else name
            for name, types in settled_topics(session, include_hidden, spin_time)]


def node_list(session: RosSession, include_hidden: bool, spin_time: float) -> list[str]:
    node = session.node
    pairs, _owners_known = settle(
        session, lambda: (sorted(node.get_node_names_and_namespaces()), endpoint_owners_known(node)),
        minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time, ready=lambda snap: snap[1])
    names = set()
    for name, namespace in pairs:
        full = f"{namespace.rstrip('/')}/{name}"
        if include_hidden or not is_hidden_name(full):
            names.add(full)
    return sorted(names)


def topic_info(session: RosSession, topic: str, verbose: bool, spin_time: float) -> list[str]:
    node = session.node
    types = wait_for_topic(session, topic, timeout=spin_time)
    # the topic may be known through one participant's endpoints before another's have arrived:
    # wait as long as a listing does for the graph to settle
    publishers, subscriptions = settle(
        session,
        lambda: (node.get_publishers_info_by_topic(topic), node.get_subscriptions_info_by_topic(topic)),
        minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=max(spin_time, 0.6),
        ready=lambda snap: owners_known(snap[0] + snap[1]))
    subscriptions = [s for s in subscriptions if not (s.node_name == session.node.get_name())]
    type_line = f"Type: {', '.join(types)}"
    if not verbose:
        return [type_line, f"Publisher count: {len(publishers)}", f"Subscription count: {len(subscriptions)}"]
    lines = [type_line, "", f"Publisher count: {len(publishers)}", ""]
    for endpoint in publishers:
        lines += [str(endpoint), ""]
    lines += [f"Subscription count: {len(subscriptions)}", ""]
    for endpoint in subscriptions:
        lines += [str(endpoint), ""]
    return lines


def topic_type(session: RosSession, topic: str, include_hidden: bool, spin_time: float) -> list[str] | int:
    """``ros2 topic type``: the topic's types once it is in the graph; 1 (nothing printed) if it is not
    within ``spin_time``."""
    found: list[str] = []

    def present() -> bool:
        found[:] = dict(session.node.get_topic_names_and_types()).get(topic, [])
        return bool(found) and (include_hidden or not is_hidden_name(topic))

    if not session.spin_until(present, spin_time):
        if session.stopping:
            raise KeyboardInterrupt
        return 1
    return list(found)


def topic_find(session: RosSession, topic_type: str, count: bool, include_hidden: bool,
               spin_time: float) -> list[str]:
    """``ros2 topic find``: the topics that have ``topic_type`` (``count``: how many)."""
    names = [name for name, types in settled_topics(session, include_hidden, spin_time) if topic_type in types]
    return [str(len(names))] if count else names
