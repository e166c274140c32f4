"""``uavtrack node list|info``, as ``ros2 node`` (code: ``introspection``)."""

from __future__ import annotations

from uavtrack_tools.cli.common import add_verbs, in_session
from uavtrack_tools.introspection import graph, node

GROUP = "node"
HELP = "nodes: list, info"


def register(group, common) -> None:
    verbs = add_verbs(group)
    listing = verbs.add_parser("list", parents=[common], help="list nodes",
                               description="List the fully qualified names of the graph's nodes.")
    listing.add_argument("-a", "--all", action="store_true", help="show hidden nodes too")
    listing.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    listing.set_defaults(handler=in_session("node_list", lambda session, a: graph.node_list(
        session, a.all, a.spin_time)))

    info = verbs.add_parser("info", parents=[common], help="show a node's topics, services and actions",
                            description="Print a node's subscribers, publishers, service servers and "
                                        "clients and action servers and clients, like 'ros2 node info'.")
    info.add_argument("node_name", metavar="NODE", help="fully qualified node name (e.g. /uav1/uav)")
    info.add_argument("--include-hidden", action="store_true", help="show hidden topics and services too")
    info.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    info.set_defaults(handler=in_session("node_info", lambda session, a: node.node_info(
        session, a.node_name, a.include_hidden, a.spin_time)))
