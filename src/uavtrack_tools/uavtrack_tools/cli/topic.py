"""``uavtrack topic list|echo|hz|info|type|find|pub|bw``, as ``ros2 topic`` (code: ``introspection``)."""

from __future__ import annotations

from uavtrack_tools.argtypes import nonnegative_int, positive_float, positive_int
from uavtrack_tools.cli.common import add_verbs, in_session
from uavtrack_tools.introspection import bw, echo, graph, hz, pub
from uavtrack_tools.ros.graph import absolute_topic

GROUP = "topic"
HELP = "topics: list, echo, hz, bw, info, type, find, pub"

#: ``topic pub``'s QoS options and the rclpy enumeration whose short keys they take (checked when the
#: command runs: building the parser must not import rclpy)
_QOS_CHOICES = {"qos_profile": "QoSPresetProfiles", "qos_history": "QoSHistoryPolicy",
                "qos_reliability": "QoSReliabilityPolicy", "qos_durability": "QoSDurabilityPolicy"}


def register(group, common) -> None:
    verbs = add_verbs(group)
    listing = verbs.add_parser("list", parents=[common], help="list topics",
                               description="List the topics of the graph.")
    listing.add_argument("-t", "--show-types", action="store_true", help="show each topic's type")
    listing.add_argument("--include-hidden-topics", action="store_true", help="show hidden topics too")
    listing.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    listing.set_defaults(handler=in_session("topic_list", lambda session, a: graph.topic_list(
        session, a.show_types, a.include_hidden_topics, a.spin_time)))

    printer = verbs.add_parser("echo", parents=[common], help="print messages of a topic",
                               description="Print messages as YAML, separated by '---'.")
    printer.add_argument("topic", help="topic name")
    printer.add_argument("type", nargs="?", help="message type (default: detected from the graph)")
    printer.add_argument("--once", action="store_true", help="print one message and exit")
    printer.add_argument("--field", metavar="A.B", help="print only this (dotted) field")
    printer.add_argument("--timeout", type=float, metavar="S",
                         help="fail (exit 1) if no message arrives within S seconds")
    printer.set_defaults(handler=in_session("topic_echo", lambda session, a: echo.echo(
        session, absolute_topic(a.topic), a.type, a.once, a.field, a.timeout)))

    rate = verbs.add_parser("hz", parents=[common], help="print the receive rate of a topic",
                            description="Print the average receive rate every second.")
    rate.add_argument("topic", help="topic name")
    rate.add_argument("-w", "--window", type=positive_int, default=10000, metavar="N",
                      help="messages in the averaging window")
    rate.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    rate.set_defaults(handler=in_session("topic_hz", lambda session, a: hz.hz(
        session, absolute_topic(a.topic), a.window, a.duration)))

    info = verbs.add_parser("info", parents=[common], help="show a topic's type and endpoints",
                            description="Print a topic's type and publisher/subscription counts.")
    info.add_argument("topic", help="topic name")
    info.add_argument("-v", "--verbose", action="store_true", help="list every endpoint with its QoS")
    info.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    info.set_defaults(handler=in_session("topic_info", lambda session, a: graph.topic_info(
        session, absolute_topic(a.topic), a.verbose, a.spin_time)))

    kind = verbs.add_parser("type", parents=[common], help="print a topic's type",
                            description="Print a topic's type (exit 1, printing nothing, if it is not found).")
    kind.add_argument("topic", help="topic name")
    kind.add_argument("--include-hidden-topics", action="store_true", help="consider hidden topics too")
    kind.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    kind.set_defaults(handler=in_session("topic_type", lambda session, a: graph.topic_type(
        session, absolute_topic(a.topic), a.include_hidden_topics, a.spin_time)))

    find = verbs.add_parser("find", parents=[common], help="list the topics of a type",
                            description="List the topics of a given message type.")
    find.add_argument("topic_type", metavar="TYPE", help="message type (e.g. nav_msgs/msg/Odometry)")
    find.add_argument("-c", "--count-topics", action="store_true", help="print only the number of topics")
    find.add_argument("--include-hidden-topics", action="store_true", help="consider hidden topics too")
    find.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")
    find.set_defaults(handler=in_session("topic_find", lambda session, a: graph.topic_find(
        session, a.topic_type, a.count_topics, a.include_hidden_topics, a.spin_time)))

    _register_pub(verbs, common)

    band = verbs.add_parser("bw", parents=[common], help="print the bandwidth a topic uses",
                            description="Print the received bandwidth of a topic every second, like "
                                        "'ros2 topic bw' (sizes of the serialized messages, 1 KB = 1000 B).")
    band.add_argument("topic", help="topic name")
    band.add_argument("-w", "--window", type=positive_int, default=100, metavar="WINDOW",
                      help="messages in the averaging window (default 100)")
    band.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    band.set_defaults(handler=in_session("topic_bw", lambda session, a: bw.bw(
        session, absolute_topic(a.topic), a.window, a.duration)))


def _register_pub(verbs, common) -> None:
    cmd = verbs.add_parser("pub", parents=[common], help="publish a message given as YAML",
                           description="Publish a message to a topic, like 'ros2 topic pub'. VALUES is YAML, "
                                       "e.g. \"{header: auto, vector: {x: 1.0}}\" ('header: auto' and "
                                       "'stamp: now' take the time of each publication).")
    cmd.add_argument("topic", help="topic name (e.g. /chatter)")
    cmd.add_argument("type", help="message type (e.g. std_msgs/msg/String or std_msgs/String)")
    cmd.add_argument("values", nargs="?", default="{}", help="field values in YAML (default: the type's defaults)")
    cmd.add_argument("-r", "--rate", type=positive_float, default=1.0, metavar="N",
                     help="publishing rate in Hz (default 1)")
    cmd.add_argument("-p", "--print", type=int, default=1, metavar="N", dest="print_nth",
                     help="print only every N-th published message (default 1; 0: none)")
    how_many = cmd.add_mutually_exclusive_group()
    how_many.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    how_many.add_argument("-t", "--times", type=nonnegative_int, default=0, metavar="N",
                          help="publish N messages and exit")
    cmd.add_argument("-w", "--wait-matching-subscriptions", type=nonnegative_int, metavar="N",
                     help="wait for N matching subscriptions first (default 1 with --once/--times, else 0)")
    cmd.add_argument("--max-wait-time-secs", type=positive_float, metavar="S",
                     help="give up (exit 1) if the subscriptions have not matched within S seconds")
    cmd.add_argument("--keep-alive", type=positive_float, default=0.1, metavar="S",
                     help="stay alive S seconds after the last message (default 0.1)")
    cmd.add_argument("--qos-profile", default="default", metavar="PRESET",
                     help="QoS preset to publish with: default (reliable, volatile, keep_last 10), system_default, "
                          "sensor_data, services_default, parameters, parameter_events, ...")
    cmd.add_argument("--qos-depth", type=nonnegative_int, metavar="N", help="override the preset's depth")
    cmd.add_argument("--qos-history", metavar="{keep_last,keep_all,system_default}",
                     help="override the preset's history")
    cmd.add_argument("--qos-reliability", metavar="{reliable,best_effort,system_default,best_available}",
                     help="override the preset's reliability")
    cmd.add_argument("--qos-durability", metavar="{volatile,transient_local,system_default,best_available}",
                     help="override the preset's durability")
    cmd.set_defaults(handler=_publish, command_parser=cmd)


def _publish(args, parser) -> int:
    import rclpy.qos

    for option, enumeration in _QOS_CHOICES.items():
        value, keys = getattr(args, option), getattr(rclpy.qos, enumeration).short_keys()
        if value is not None and value not in keys:
            args.command_parser.error(f"--{option.replace('_', '-')}: {value!r} is not one of {', '.join(keys)}")
    options = pub.PubOptions(rate=args.rate, print_nth=args.print_nth, times=1 if args.once else args.times,
                             wait_matching=args.wait_matching_subscriptions, max_wait_s=args.max_wait_time_secs,
                             keep_alive_s=args.keep_alive, qos_profile=args.qos_profile, qos_depth=args.qos_depth,
                             qos_history=args.qos_history, qos_reliability=args.qos_reliability,
                             qos_durability=args.qos_durability)
    pub.prepare_message(args.type, args.values)   # a bad type or value fails before a node starts
    return in_session("topic_pub", lambda session, a: pub.publish(
        session, absolute_topic(a.topic), a.type, a.values, options))(args, parser)
