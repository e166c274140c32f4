"""The ``uavtrack`` command line: ``topic``, ``node`` and ``bag`` tools modelled on ros2cli.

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


def _register_node_commands(subparsers, common) -> None:
    listing = subparsers.add_parser("list", parents=[common], help="list nodes",
                                    description="List the fully qualified names of the graph's nodes.")
    listing.add_argument("-a", "--all", action="store_true", help="show hidden nodes too")
    listing.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    listing.set_defaults(handler=_node_list)


def build_parser() -> argparse.ArgumentParser:
    common = _common_options()
    parser = argparse.ArgumentParser(prog="uavtrack", parents=[common],
                                     description="Introspection and recording tools for uavtrack's ROS 2 graph.")
    groups = parser.add_subparsers(dest="group", metavar="{topic,node,bag,live}", required=True)
    for name, help_text, register in (
        ("topic", "topics: list, echo, hz, info", _register_topic_commands),
        ("node", "nodes: list", _register_node_commands),
        ("bag", "bags: record, info, reindex, analyze", register_bag_commands),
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
