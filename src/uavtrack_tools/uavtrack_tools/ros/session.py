"""A short-lived rclpy node for command-line tools, shut down cleanly however it ends.

rclpy is imported only when a session opens, so commands that need no ROS start fast.
SIGINT and SIGTERM set ``stopping`` instead of raising inside a callback; the node is
destroyed and the context shut down on every exit, so no Fast DDS segment leaks.
"""

from __future__ import annotations

import os
import signal
import time
from typing import Callable


class CommandFailed(RuntimeError):
    """A command could not do its job (topic not found, timeout...): exit status 1."""

    exit_code = 1


def apply_domain_id(domain_id: int | None) -> None:
    """Set ROS_DOMAIN_ID for the rclpy context about to be created (None: keep the environment's)."""
    if domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)


def session_node_name(purpose: str, pid: int, hidden: bool = True) -> str:
    """The node name of a ``RosSession`` for ``purpose`` in process ``pid``."""
    return f"{'_uavtrack_' if hidden else 'uavtrack_'}{purpose}_{pid}"


class RosSession:
    """``with RosSession('topic_echo') as session: session.node ...``"""

    def __init__(self, purpose: str, use_sim_time: bool = False, hidden: bool = True):
        self.node_name = session_node_name(purpose, os.getpid(), hidden)
        self.use_sim_time = use_sim_time
        self.stopping = False
        self.node = None
        self._previous_handlers: dict[int, object] = {}

    def _request_stop(self, signum, frame) -> None:
        self.stopping = True

    def __enter__(self) -> "RosSession":
        import rclpy
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous_handlers[signum] = signal.signal(signum, self._request_stop)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, True)] if self.use_sim_time else []
        self.node = rclpy.create_node(self.node_name, parameter_overrides=overrides)
        return self

    def __exit__(self, *exc) -> None:
        import rclpy

        try:
            if self.node is not None:
                self.node.destroy_node()
        finally:
            rclpy.try_shutdown()
            for signum, handler in self._previous_handlers.items():
                signal.signal(signum, handler)

    def spin_once(self, timeout: float = 0.05) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=timeout)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` or until a stop is requested."""
        deadline = time.monotonic() + seconds
        while not self.stopping and time.monotonic() < deadline:
            self.spin_once(min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_reporting(self, report: Callable[[], None], duration: float | None) -> None:
        """Spin until a stop request or ``duration`` seconds (None: no end), calling ``report()`` once a
        second (``topic hz``, ``topic bw``)."""
        end = None if duration is None else time.monotonic() + duration
        next_report = time.monotonic() + 1.0
        while not self.stopping and (end is None or time.monotonic() < end):
            self.spin_once(0.02)
            if time.monotonic() >= next_report:
                next_report += 1.0
                report()

    def spin_until(self, done: Callable[[], bool], timeout: float | None) -> bool:
        """Spin until ``done()`` (True), a stop request or ``timeout`` seconds (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.stopping:
            if done():
                return True
            if deadline is not None and time.monotonic() >= deadline:
                return False
            self.spin_once(0.05)
        return False
