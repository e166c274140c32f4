"""How every uavtrack node process starts and stops.

Exit codes: 0 finished or stopped by SIGINT/SIGTERM; 2 invalid parameters
(nothing was started); 1 any other failure. rclpy's own signal handlers turn
SIGINT and SIGTERM into a clean shutdown, so no Fast DDS segment is left behind.
"""

from __future__ import annotations

import faulthandler
import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from uavtrack_core.scenario import ScenarioError

#: seconds a node may take to destroy itself and shut rclpy down before its threads' stacks are dumped
EXIT_HANG_REPORT_S = 2.0


def run_node(make_node: Callable[[], "rclpy.node.Node"], args=None) -> int:
    """Init rclpy, build the node, spin until it reports done (``node.done`` Future) or a signal."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    code = 0
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        done = getattr(node, "done", None)
        if done is not None:
            executor.spin_until_future_complete(done)
            code = int(done.result() or 0) if done.done() else 0
        else:
            executor.spin()
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        # a node that hangs while closing says where (in its log) instead of waiting silently for SIGKILL
        faulthandler.dump_traceback_later(EXIT_HANG_REPORT_S, exit=False)
        if node is not None:
            closing = getattr(node, "close", None)
            if closing is not None:
                closing()
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return code
