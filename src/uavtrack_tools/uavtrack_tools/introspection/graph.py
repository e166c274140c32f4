"""Graph queries behind ``uavtrack topic list|info`` and ``uavtrack node list``."""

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


def topic_list(session: RosSession, show_types: bool, include_hidden: bool, spin_time: float) -> list[str]:
    node = session.node
    topics = settle(session, lambda: sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types()),
                    minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time)
    lines = []
    for name, types in topics:
        if not include_hidden and is_hidden_name(name):
            continue
        lines.append(f"{name} [{', '.join(types)}]" if show_types else name)
    return lines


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
