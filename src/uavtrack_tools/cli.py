"""The ``uavtrack`` command line: ``topic``, ``node``, ``param`` and ``bag`` tools modelled on ros2cli.

Exit status: 0 success, 1 runtime failure (topic not found, timeout...), 2 usage or bad
input (argparse's convention). Every command takes ``--domain-id N``; rclpy is imported
only by the commands that talk to ROS.
"""

from __future__ import annotations

import argparse
import os
import sys

from .bag.commands import register_bag_commands
from .live.command import register_live_command
from .secure.commands import register_keystore_commands


def _common_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--domain-id", type=int, metavar="N", default=argparse.SUPPRESS,
                        help="ROS_DOMAIN_ID to use (default: the environment's)")
    return common


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, not {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be greater than 0, not {text}")
    return value


def _register_topic_commands(subparsers, common) -> None:
    listing = subparsers.add_parser("list", parents=[common], help="list topics",
                                    description="List the topics of the graph.")
    listing.add_argument("-t", "--show-types", action="store_true", help="show each topic's type")
    listing.add_argument("--include-hidden-topics", action="store_true", help="show hidden topics too")
    listing.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    listing.set_defaults(handler=_topic_list)

    echo = subparsers.add_parser("echo", parents=[common], help="print messages of a topic",
                                 description="Print messages as YAML, separated by '---'.")
    echo.add_argument("topic", help="topic name")
    echo.add_argument("type", nargs="?", help="message type (default: detected from the graph)")
    echo.add_argument("--once", action="store_true", help="print one message and exit")
    echo.add_argument("--field", metavar="A.B", help="print only this (dotted) field")
    echo.add_argument("--timeout", type=float, metavar="S",
                      help="fail (exit 1) if no message arrives within S seconds")
    echo.set_defaults(handler=_topic_echo)

    rate = subparsers.add_parser("hz", parents=[common], help="print the receive rate of a topic",
                                 description="Print the average receive rate every second.")
    rate.add_argument("topic", help="topic name")
    rate.add_argument("-w", "--window", type=_positive_int, default=10000, metavar="N",
                      help="messages in the averaging window")
    rate.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    rate.set_defaults(handler=_topic_hz)

    info = subparsers.add_parser("info", parents=[common], help="show a topic's type and endpoints",
                                 description="Print a topic's type and publisher/subscription counts.")
    info.add_argument("topic", help="topic name")
    info.add_argument("-v", "--verbose", action="store_true", help="list every endpoint with its QoS")
    info.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    info.set_defaults(handler=_topic_info)

    _register_topic_pub(subparsers, common)

    band = subparsers.add_parser("bw", parents=[common], help="print the bandwidth a topic uses",
                                 description="Print the received bandwidth of a topic every second, like "
                                             "'ros2 topic bw' (sizes of the serialized messages, 1 KB = 1000 B).")
    band.add_argument("topic", help="topic name")
    band.add_argument("-w", "--window", type=_positive_int, default=100, metavar="WINDOW",
                      help="messages in the averaging window (default 100)")
    band.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    band.set_defaults(handler=_topic_bw)


#: ``topic pub``'s QoS options and the rclpy enumeration whose short keys they take (checked when the
#: command runs: building the parser must not import rclpy)
_QOS_CHOICES = {"qos_profile": "QoSPresetProfiles", "qos_history": "QoSHistoryPolicy",
                "qos_reliability": "QoSReliabilityPolicy", "qos_durability": "QoSDurabilityPolicy"}


def _register_topic_pub(subparsers, common) -> None:
    pub = subparsers.add_parser("pub", parents=[common], help="publish a message given as YAML",
                                description="Publish a message to a topic, like 'ros2 topic pub'. VALUES is YAML, "
                                            "e.g. \"{header: auto, vector: {x: 1.0}}\" ('header: auto' and "
                                            "'stamp: now' take the time of each publication).")
    pub.add_argument("topic", help="topic name (e.g. /chatter)")
    pub.add_argument("type", help="message type (e.g. std_msgs/msg/String or std_msgs/String)")
    pub.add_argument("values", nargs="?", default="{}", help="field values in YAML (default: the type's defaults)")
    pub.add_argument("-r", "--rate", type=_positive_float, default=1.0, metavar="N",
                     help="publishing rate in Hz (default 1)")
    pub.add_argument("-p", "--print", type=int, default=1, metavar="N", dest="print_nth",
                     help="print only every N-th published message (default 1; 0: none)")
    how_many = pub.add_mutually_exclusive_group()
    how_many.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    how_many.add_argument("-t", "--times", type=_nonnegative_int, default=0, metavar="N",
                          help="publish N messages and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=_nonnegative_int, metavar="N",
                     help="wait for N matching subscriptions first (default 1 with --once/--times, else 0)")
    pub.add_argument("--max-wait-time-secs", type=_positive_float, metavar="S",
                     help="give up (exit 1) if the subscriptions have not matched within S seconds")
    pub.add_argument("--keep-alive", type=_positive_float, default=0.1, metavar="S",
                     help="stay alive S seconds after the last message (default 0.1)")
    pub.add_argument("--qos-profile", default="default", metavar="PRESET",
                     help="QoS preset to publish with: default (reliable, volatile, keep_last 10), system_default, "
                          "sensor_data, services_default, parameters, parameter_events, ...")
    pub.add_argument("--qos-depth", type=_nonnegative_int, metavar="N", help="override the preset's depth")
    pub.add_argument("--qos-history", metavar="{keep_last,keep_all,system_default}",
                     help="override the preset's history")
    pub.add_argument("--qos-reliability", metavar="{reliable,best_effort,system_default,best_available}",
                     help="override the preset's reliability")
    pub.add_argument("--qos-durability", metavar="{volatile,transient_local,system_default,best_available}",
                     help="override the preset's durability")
    pub.set_defaults(handler=_topic_pub, command_parser=pub)


def _register_node_commands(subparsers, common) -> None:
    listing = subparsers.add_parser("list", parents=[common], help="list nodes",
                                    description="List the fully qualified names of the graph's nodes.")
    listing.add_argument("-a", "--all", action="store_true", help="show hidden nodes too")
    listing.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    listing.set_defaults(handler=_node_list)

    info = subparsers.add_parser("info", parents=[common], help="show a node's topics, services and actions",
                                 description="Print a node's subscribers, publishers, service servers and "
                                             "clients and action servers and clients, like 'ros2 node info'.")
    info.add_argument("node_name", metavar="NODE", help="fully qualified node name (e.g. /uav1/uav)")
    info.add_argument("--include-hidden", action="store_true", help="show hidden topics and services too")
    info.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    info.set_defaults(handler=_node_info)


def _register_param_commands(subparsers, common) -> None:
    def node_options(parser, optional=False):
        parser.add_argument("node_name", metavar="NODE", nargs="?" if optional else None,
                            help="node name (e.g. /base_station)" + (" (default: every node)" if optional else ""))
        parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                            help="wait at most S seconds for the node, its parameter services and each answer (default 5)")
        parser.add_argument("--include-hidden-nodes", action="store_true", help="consider hidden nodes too")

    listing = subparsers.add_parser("list", parents=[common], help="list a node's parameters",
                                    description="List the parameters of a node (of every node if none is given).")
    node_options(listing, optional=True)
    listing.add_argument("--filter", metavar="REGEX", help="only parameters matching REGEX (re.match)")
    listing.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX",
                         help="only parameters with these prefixes")
    listing.add_argument("--param-type", action="store_true", help="show each parameter's type")
    listing.set_defaults(handler=_param_list)

    get = subparsers.add_parser("get", parents=[common], help="print a parameter's value",
                                description="Print a parameter's value, like 'ros2 param get'.")
    node_options(get)
    get.add_argument("parameter_name", metavar="NAME", help="parameter name (e.g. uav.turn_limit)")
    get.add_argument("--hide-type", action="store_true", help="print only the value")
    get.set_defaults(handler=_param_get)

    put = subparsers.add_parser("set", parents=[common], help="set a parameter",
                                description="Set a parameter; VALUE is YAML and its type is guessed as ros2 "
                                            "does ('[2]' is an integer array). Exit 1 if the node refuses it.")
    node_options(put)
    put.add_argument("parameter_name", metavar="NAME", help="parameter name")
    put.add_argument("value", metavar="VALUE", help="new value (YAML)")
    put.set_defaults(handler=_param_set)

    describe = subparsers.add_parser("describe", parents=[common], help="print parameters' descriptors",
                                     description="Print each parameter's type, description and constraints "
                                                 "(read-only, range), like 'ros2 param describe'.")
    node_options(describe)
    describe.add_argument("parameter_names", metavar="NAME", nargs="+", help="parameter names")
    describe.set_defaults(handler=_param_describe)

    dump = subparsers.add_parser("dump", parents=[common], help="print a node's parameters as a params file",
                                 description="Print every parameter of a node as a ROS 2 params file (YAML).")
    node_options(dump)
    dump.set_defaults(handler=_param_dump)


def build_parser() -> argparse.ArgumentParser:
    common = _common_options()
    parser = argparse.ArgumentParser(prog="uavtrack", parents=[common],
                                     description="Introspection and recording tools for uavtrack's ROS 2 graph.")
    groups = parser.add_subparsers(dest="group", metavar="{topic,node,param,bag,keystore,live}", required=True)
    for name, help_text, register in (
        ("topic", "topics: list, echo, hz, bw, info, pub", _register_topic_commands),
        ("node", "nodes: list, info", _register_node_commands),
        ("param", "parameters of running nodes: list, get, set, describe, dump", _register_param_commands),
        ("bag", "bags: record, play, info, reindex, analyze", register_bag_commands),
        ("keystore", "the secure transport: create", register_keystore_commands),
    ):
        group = groups.add_parser(name, parents=[common], help=help_text, description=help_text)
        register(group.add_subparsers(dest="command", metavar="COMMAND", required=True), common)
    register_live_command(groups, common)
    return parser


def _session(purpose: str):
    from .introspection_session import RosSession

    return RosSession(purpose)


def _topic_list(args, parser) -> int:
    from .introspection_graph import topic_list

    with _session("topic_list") as session:
        lines = topic_list(session, args.show_types, args.include_hidden_topics, args.spin_time)
    print("\n".join(lines))
    return 0


def _topic_echo(args, parser) -> int:
    from .introspection_echo import echo
    from .introspection_graph import absolute_topic

    with _session("topic_echo") as session:
        return echo(session, absolute_topic(args.topic), args.type, args.once, args.field, args.timeout)


def _topic_hz(args, parser) -> int:
    from .introspection_graph import absolute_topic
    from .introspection_hz import hz

    with _session("topic_hz") as session:
        return hz(session, absolute_topic(args.topic), args.window, args.duration)


def _topic_info(args, parser) -> int:
    from .introspection_graph import absolute_topic, topic_info

    with _session("topic_info") as session:
        lines = topic_info(session, absolute_topic(args.topic), args.verbose, args.spin_time)
    print("\n".join(lines))
    return 0


def _node_list(args, parser) -> int:
    from .introspection_graph import node_list

    with _session("node_list") as session:
        lines = node_list(session, args.all, args.spin_time)
    print("\n".join(lines))
    return 0


def _topic_bw(args, parser) -> int:
    from .introspection_bw import bw
    from .introspection_graph import absolute_topic

    with _session("topic_bw") as session:
        return bw(session, absolute_topic(args.topic), args.window, args.duration)


def _topic_pub(args, parser) -> int:
    from .introspection_graph import absolute_topic
    import rclpy.qos

    from .introspection_pub import PubOptions, prepare_message, publish

    for option, enumeration in _QOS_CHOICES.items():
        value, keys = getattr(args, option), getattr(rclpy.qos, enumeration).short_keys()
        if value is not None and value not in keys:
            args.command_parser.error(f"--{option.replace('_', '-')}: {value!r} is not one of {', '.join(keys)}")
    options = PubOptions(rate=args.rate, print_nth=args.print_nth, times=1 if args.once else args.times,
                         wait_matching=args.wait_matching_subscriptions, max_wait_s=args.max_wait_time_secs,
                         keep_alive_s=args.keep_alive, qos_profile=args.qos_profile, qos_depth=args.qos_depth,
                         qos_history=args.qos_history, qos_reliability=args.qos_reliability,
                         qos_durability=args.qos_durability)
    prepare_message(args.type, args.values)   # a bad type or value fails before a node starts
    with _session("topic_pub") as session:
        return publish(session, absolute_topic(args.topic), args.type, args.values, options)


def _node_info(args, parser) -> int:
    from .introspection_node import node_info

    with _session("node_info") as session:
        lines = node_info(session, args.node_name, args.include_hidden, args.spin_time)
    print("\n".join(lines))
    return 0


def _param_list(args, parser) -> int:
    from .introspection_param import param_list

    with _session("param_list") as session:
        lines = param_list(session, args.node_name, args.filter, args.param_prefixes, args.param_type,
                           args.include_hidden_nodes, args.timeout)
    if lines:
        print("\n".join(lines))
    return 0


def _param_get(args, parser) -> int:
    from .introspection_param import param_get

    with _session("param_get") as session:
        print(param_get(session, args.node_name, args.parameter_name, args.hide_type, args.timeout))
    return 0


def _param_set(args, parser) -> int:
    from .introspection_param import param_set

    with _session("param_set") as session:
        return 0 if param_set(session, args.node_name, args.parameter_name, args.value, args.timeout) else 1


def _param_describe(args, parser) -> int:
    from .introspection_param import param_describe

    with _session("param_describe") as session:
        print("\n".join(param_describe(session, args.node_name, args.parameter_names, args.timeout)))
    return 0


def _param_dump(args, parser) -> int:
    from .introspection_param import param_dump

    with _session("param_dump") as session:
        print(param_dump(session, args.node_name, args.timeout))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .domains import with_discovery_profile
    from .introspection_session import CommandFailed, apply_domain_id

    apply_domain_id(getattr(args, "domain_id", None))
    with_discovery_profile(os.environ)   # before rclpy starts: found by, and finding, the graph sooner
    try:
        return args.handler(args, parser)
    except CommandFailed as error:
        print(f"uavtrack {args.group} {args.command}: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
