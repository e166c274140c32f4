"""``uavtrack live``: serve every topic of the graph to Foxglove over its WebSocket protocol.

Prints ``Foxglove WebSocket server listening on ws://HOST:PORT`` once viewers can connect, then one
line per topic advertised or unadvertised; SIGINT or SIGTERM stops it. Exit 1 when the server cannot
start (the port is taken, the address is not this machine's).
"""

from __future__ import annotations

import argparse
import sys

DEFAULT_PORT = 8765


def port_number(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a TCP port is in [0, 65535], not {value}")
    return value


def register_live_command(groups, common) -> None:
    """Add ``live`` to the ``uavtrack`` command groups."""
    live = groups.add_parser(
        "live", parents=[common], help="serve the graph's topics to Foxglove (WebSocket)",
        description="Serve every topic of the graph, as it happens, to Foxglove over its WebSocket protocol "
                    "(as foxglove_bridge does): one channel per topic, CDR messages with their ros2msg "
                    "definitions. Open Foxglove and connect to ws://localhost:PORT.")
    live.add_argument("--port", type=port_number, default=DEFAULT_PORT, help="TCP port (0: any free one)")
    live.add_argument("--host", default="127.0.0.1",
                      help="address to listen on (0.0.0.0: every interface, for viewers on other machines)")
    live.add_argument("--use-sim-time", action="store_true",
                      help="/clock drives the server's time and the messages' log times")
    live.add_argument("--include-hidden-topics", action="store_true", help="forward hidden topics too")
    live.add_argument("--latched-depth", type=int, metavar="N", default=None,
                      help="samples of each transient-local topic a late viewer gets at once, the latest last "
                           "(default: 100, what a late ROS subscriber to uavtrack's topics gets; 1: the latest "
                           "only; at most 1000)")
    live.set_defaults(handler=run_live, command="")


def run_live(args, parser) -> int:
    if args.latched_depth is not None and not 1 <= args.latched_depth <= 1000:
        parser.error(f"--latched-depth must be in [1, 1000], not {args.latched_depth}")
    import foxglove
    from rclpy.executors import SingleThreadedExecutor

    from ..introspection_session import RosSession
    from .bridge import LiveBridge
    from .forwarder import LiveForwarder, open_server
    from .launch import LIVE_PURPOSE

    forwarder = LiveForwarder(foxglove.Context())
    try:
        server = open_server(forwarder, args.host, args.port, args.use_sim_time)
    except Exception as error:     # the SDK raises a RuntimeError-like error of its own
        print(f"uavtrack live: cannot serve on {args.host}:{args.port}: {error}", file=sys.stderr)
        return 1
    try:
        with RosSession(LIVE_PURPOSE, hidden=False) as session:
            print(f"Foxglove WebSocket server listening on ws://{args.host}:{server.port}", flush=True)
            executor = SingleThreadedExecutor()
            executor.add_node(session.node)
            bridge = LiveBridge(session.node, forwarder, server, use_sim_time=args.use_sim_time,
                                include_hidden=args.include_hidden_topics, latched_depth=args.latched_depth,
                                log=lambda text: print(text, flush=True))
            try:
                bridge.run(executor, lambda: session.stopping)
            finally:
                bridge.close()
                executor.shutdown(timeout_sec=1.0)
                total = sum(forwarder.forwarded.values())
                print(f"forwarded {total} messages: " + ", ".join(
                    f"{topic} {count}" for topic, count in sorted(forwarder.forwarded.items())), flush=True)
    finally:
        server.stop()
    return 0
