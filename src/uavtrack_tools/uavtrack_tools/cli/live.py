"""``uavtrack live``: serve every topic of the graph to Foxglove over its WebSocket protocol (code: ``live``).

Exit 1 when the server cannot start (the port is taken, the address is not this machine's).
"""

from __future__ import annotations

from uavtrack_tools.argtypes import port_number

GROUP = "live"
HELP = "serve the graph's topics to Foxglove (WebSocket)"
DESCRIPTION = ("Serve every topic of the graph, as it happens, to Foxglove over its WebSocket protocol "
               "(as foxglove_bridge does): one channel per topic, CDR messages with their ros2msg "
               "definitions. Open Foxglove and connect to ws://localhost:PORT.")


def register(group, common) -> None:
    from uavtrack_tools.live.server import DEFAULT_PORT

    group.add_argument("--port", type=port_number, default=DEFAULT_PORT, help="TCP port (0: any free one)")
    group.add_argument("--host", default="127.0.0.1",
                       help="address to listen on (0.0.0.0: every interface, for viewers on other machines)")
    group.add_argument("--use-sim-time", action="store_true",
                       help="/clock drives the server's time and the messages' log times")
    group.add_argument("--include-hidden-topics", action="store_true", help="forward hidden topics too")
    group.add_argument("--latched-depth", type=int, metavar="N", default=None,
                       help="samples of each transient-local topic a late viewer gets at once, the latest last "
                            "(default: 100, what a late ROS subscriber to uavtrack's topics gets; 1: the latest "
                            "only; at most 1000)")
    group.set_defaults(handler=_live, command="")


def _live(args, parser) -> int:
    if args.latched_depth is not None and not 1 <= args.latched_depth <= 1000:
        parser.error(f"--latched-depth must be in [1, 1000], not {args.latched_depth}")
    from uavtrack_tools.live.server import serve

    return serve(args.host, args.port, args.use_sim_time, args.include_hidden_topics, args.latched_depth)
