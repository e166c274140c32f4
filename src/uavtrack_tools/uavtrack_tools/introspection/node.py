"""``uavtrack node info``: a node's publishers, subscriptions, services and actions, as ``ros2 node info``."""

from __future__ import annotations

import sys

from uavtrack_tools.ros.graph import DISCOVERY_MINIMUM, is_hidden_name, settle
from uavtrack_tools.ros.session import CommandFailed, RosSession

#: the sections ``ros2 node info`` prints, in its order
SECTIONS = ("Subscribers", "Publishers", "Service Servers", "Service Clients", "Action Servers", "Action Clients")


def split_node_name(full_name: str) -> tuple[str, str]:
    """``/ns/name`` (or ``name``) -> ``(name, namespace)`` with namespace ``/`` at the root."""
    full_name = full_name if full_name.startswith("/") else f"/{full_name}"
    namespace, _, name = full_name.rpartition("/")
    return name, namespace or "/"


def full_node_names(node) -> list[str]:
    return [f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()]


def _endpoints(node, name: str, namespace: str) -> tuple:
    """The node's names and types for each of ``SECTIONS`` (empty lists while it is unknown)."""
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node
    from rclpy.node import NodeNameNonExistentError

    queries = (node.get_subscriber_names_and_types_by_node, node.get_publisher_names_and_types_by_node,
               node.get_service_names_and_types_by_node, node.get_client_names_and_types_by_node,
               lambda n, ns: get_action_server_names_and_types_by_node(node, n, ns),
               lambda n, ns: get_action_client_names_and_types_by_node(node, n, ns))
    try:
        return tuple(tuple(sorted((topic, tuple(types)) for topic, types in query(name, namespace)))
                     for query in queries)
    except NodeNameNonExistentError:
        return tuple(() for _ in queries)


def node_info(session: RosSession, node_name: str, include_hidden: bool, spin_time: float) -> list[str]:
    """The lines ``ros2 node info NODE`` prints; CommandFailed if the node is not found within ``spin_time``."""
    node = session.node
    full = node_name if node_name.startswith("/") else f"/{node_name}"
    name, namespace = split_node_name(full)

    def snapshot():
        count = full_node_names(node).count(full)
        return count, _endpoints(node, name, namespace) if count else ()

    # the node is known before all its endpoints have arrived: wait until they stop changing
    count, sections = settle(session, snapshot, minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time,
                             ready=lambda snap: snap[0] > 0)
    if session.stopping:
        raise KeyboardInterrupt
    if count == 0:
        raise CommandFailed(f"Unable to find node '{full}'")
    if count > 1:
        print(f"There are {count} nodes in the graph with the exact name \"{full}\". "
              f"You are seeing information about only one of them.", file=sys.stderr)
    lines = [full]
    for title, entries in zip(SECTIONS, sections):
        lines.append(f"  {title}:")
        lines += [f"    {topic}: {', '.join(types)}" for topic, types in entries
                  if include_hidden or not is_hidden_name(topic)]
    return lines
