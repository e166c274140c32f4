"""``uavtrack live``'s server: every topic of the graph forwarded, as it happens, to Foxglove viewers.

Prints ``Foxglove WebSocket server listening on ws://HOST:PORT`` once viewers can connect, then one
line per topic advertised or unadvertised, and the count forwarded per topic at the end; SIGINT or
SIGTERM stops it.
"""

from __future__ import annotations

import sys

from uavtrack_tools.live.bridge import LiveBridge
from uavtrack_tools.live.forwarder import LiveForwarder, open_server
from uavtrack_tools.ros.session import RosSession

DEFAULT_PORT = 8765
#: the purpose of ``uavtrack live``'s ROS session (its node is ``uavtrack_live_<pid>``)
LIVE_PURPOSE = "live"


def serve(host: str, port: int, use_sim_time: bool, include_hidden: bool, latched_depth: int | None) -> int:
    """Serve until SIGINT/SIGTERM: 0, or 1 when the server cannot start (the port is taken, the address
    is not this machine's)."""
    import foxglove
    from rclpy.executors import SingleThreadedExecutor

    forwarder = LiveForwarder(foxglove.Context())
    try:
        server = open_server(forwarder, host, port, use_sim_time)
    except Exception as error:     # the SDK raises a RuntimeError-like error of its own
        print(f"uavtrack live: cannot serve on {host}:{port}: {error}", file=sys.stderr)
        return 1
    try:
        with RosSession(LIVE_PURPOSE, hidden=False) as session:
            print(f"Foxglove WebSocket server listening on ws://{host}:{server.port}", flush=True)
            executor = SingleThreadedExecutor()
            executor.add_node(session.node)
            bridge = LiveBridge(session.node, forwarder, server, use_sim_time=use_sim_time,
                                include_hidden=include_hidden, latched_depth=latched_depth,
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
