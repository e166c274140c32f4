"""``uavtrack lifecycle nodes|list|get|set``, as ``ros2 lifecycle`` (code: ``introspection.lifecycle``)."""

from __future__ import annotations

from uavtrack_tools.cli.common import add_verbs, in_session
from uavtrack_tools.introspection import lifecycle

GROUP = "lifecycle"
HELP = "managed (lifecycle) nodes: nodes, list, get, set"


def _node_options(parser, optional: bool = False) -> None:
    parser.add_argument("node_name", metavar="NODE", nargs="?" if optional else None,
                        help="managed node (e.g. /base_station)" + (" (default: every one)" if optional else ""))
    parser.add_argument("--include-hidden-nodes", action="store_true", help="consider hidden nodes too")
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="wait at most S seconds for the node and each answer (default 5)")


def register(group, common) -> None:
    verbs = add_verbs(group)
    nodes = verbs.add_parser("nodes", parents=[common], help="list the managed nodes",
                             description="List the nodes that have lifecycle services, like 'ros2 lifecycle nodes'.")
    nodes.add_argument("-a", "--all", action="store_true", help="show hidden nodes too")
    nodes.add_argument("-c", "--count-nodes", action="store_true", help="print only the number of managed nodes")
    nodes.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    nodes.set_defaults(handler=in_session("lifecycle_nodes", _nodes))

    get = verbs.add_parser("get", parents=[common], help="print a managed node's state",
                           description="Print the lifecycle state of a node (of every managed node if none is "
                                       "given), like 'ros2 lifecycle get'.")
    _node_options(get, optional=True)
    get.set_defaults(handler=in_session("lifecycle_get", lambda session, a: lifecycle.lifecycle_get(
        session, a.node_name, a.include_hidden_nodes, a.timeout)))

    listing = verbs.add_parser("list", parents=[common], help="list a node's available transitions",
                               description="List the transitions a managed node offers now, like "
                                           "'ros2 lifecycle list'.")
    _node_options(listing)
    listing.add_argument("-a", "--all", action="store_true", help="every transition of the state machine")
    listing.set_defaults(handler=in_session("lifecycle_list", lambda session, a: lifecycle.lifecycle_list(
        session, a.node_name, a.all, a.include_hidden_nodes, a.timeout)))

    put = verbs.add_parser("set", parents=[common], help="trigger a transition",
                           description="Trigger a lifecycle transition (configure, activate, deactivate, cleanup, "
                                       "shutdown, or its id), like 'ros2 lifecycle set'. Exit 1 if the node "
                                       "refuses it.")
    _node_options(put)
    put.add_argument("transition", metavar="TRANSITION", help="transition label or id")
    put.set_defaults(handler=in_session("lifecycle_set", lambda session, a: lifecycle.lifecycle_set(
        session, a.node_name, a.transition, a.include_hidden_nodes, a.timeout)))


def _nodes(session, args):
    names = lifecycle.lifecycle_nodes(session, args.all, args.spin_time)
    return [str(len(names))] if args.count_nodes else names
