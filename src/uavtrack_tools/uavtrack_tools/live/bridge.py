"""The ROS side of ``uavtrack live``: a raw subscription to every topic of the graph, forwarded as it comes.

Topics are found as the recorder finds them (``topic_discovery``: one type, a publisher, QoS adapted to
the offers) every ``discovery_period``; a topic whose publishers have all gone is drained and unadvertised,
and advertised again if it comes back. With ``use_sim_time``, ``/clock`` sets the server's time (the
Foxglove ``time`` capability) and the messages' log times (the last ``/clock`` taken), so a lockstep run
plays in simulated time; otherwise log times are the wall clock at reception. Messages are taken by polling (``polling``), not
one executor wake-up per message: the bridge must not take the CPU the lockstep chain needs.
"""

from __future__ import annotations

import time
from typing import Callable

from uavtrack_msgs_py.qos import CONTROL_DEPTH
from uavtrack_tools.live.forwarder import LiveForwarder
from uavtrack_tools.ros.discovery import is_hidden, new_topics, publishers_left, raw_subscription
from uavtrack_tools.ros.msgdefs import UnknownMessageType
from uavtrack_tools.ros.polling import EXECUTOR_PERIOD_S, POLL_PERIOD_S, handle_ready, take_messages

CLOCK_TOPIC = "/clock"
#: transient-local samples kept per topic for late viewers: what a late-joining subscriber to one of
#: uavtrack's topics receives (keep-last CONTROL_DEPTH); --latched-depth chooses another, up to the maximum
DEFAULT_LATCHED_DEPTH = CONTROL_DEPTH
MAX_LATCHED_DEPTH = 1000
#: a topic is unadvertised once it has had no publisher this long: the server sends data and control
#: messages on separate queues, and the last messages must reach the viewers before the unadvertise
VANISH_GRACE_S = 1.0


def clock_nanoseconds(data: bytes) -> int:
    """The time in a CDR ``rosgraph_msgs/Clock`` (4-byte encapsulation header, int32 sec, uint32 nanosec)."""
    little = data[1] == 1
    order = "little" if little else "big"
    sec = int.from_bytes(data[4:8], order, signed=True)
    nanosec = int.from_bytes(data[8:12], order, signed=False)
    return sec * 1_000_000_000 + nanosec


class LiveBridge:
    """Forwards the topics of ``node``'s graph to ``forwarder``; ``server`` (a foxglove WebSocketServer or
    None) gets the ``/clock`` time. ``log`` receives one line per topic advertised or unadvertised."""

    def __init__(self, node, forwarder: LiveForwarder, server=None, use_sim_time: bool = False,
                 include_hidden: bool = False,
                 latched_depth: int | None = None, discovery_period: float = 0.1,
                 log: Callable[[str], None] | None = None):
        self.node = node
        self.forwarder = forwarder
        self.server = server
        self.include_hidden = include_hidden
        self.latched_depth = latched_depth
        self.discovery_period = discovery_period
        self.log = log or (lambda text: node.get_logger().info(text))
        self._subscriptions: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.use_sim_time = use_sim_time
        self._sim_time_ns = 0
        self._gone_since: dict[str, float] = {}
        self._next_discovery = 0.0

    def _wanted(self, topic: str) -> bool:
        return self.include_hidden or not is_hidden(topic)

    def discover(self) -> None:
        """Follow every topic that has appeared, drop every one that has gone."""
        for topic in new_topics(self.node, self._subscriptions.keys() | self._skipped, self._wanted):
            if topic.reason:
                self._skip(topic.name, topic.reason)
            else:
                self._follow(topic.name, topic.type_name, [p.qos_profile for p in topic.publishers])
        now = time.monotonic()
        for topic in list(self._subscriptions):
            if publishers_left(self.node, topic):
                self._gone_since.pop(topic, None)
            elif now - self._gone_since.setdefault(topic, now) >= VANISH_GRACE_S:
                self._drop(topic)

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.node.get_logger().warning(f"not forwarding '{topic}': {reason}")

    def _latched_depth(self, offered) -> int:
        """How many samples of a topic late viewers get: none for a volatile topic; else ``latched_depth``,
        by default uavtrack's keep-last depth (DDS discovery does not carry a writer's depth: rclpy reports
        history unknown, depth 0, for another process's publisher)."""
        from rclpy.qos import DurabilityPolicy

        if not all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered):
            return 0
        return DEFAULT_LATCHED_DEPTH if self.latched_depth is None else min(self.latched_depth, MAX_LATCHED_DEPTH)

    def _follow(self, topic: str, type_name: str, offered) -> None:
        try:
            self.forwarder.advertise(topic, type_name, self._latched_depth(offered))
            self._subscriptions[topic], qos = raw_subscription(self.node, topic, type_name, offered,
                                                               self._callback(topic))
        except UnknownMessageType as error:
            self.forwarder.unadvertise(topic)
            self._skip(topic, str(error))
            return
        self.log(f"advertised '{topic}' ({type_name}, {qos.reliability.name.lower()}, "
                 f"{qos.durability.name.lower()})")

    def now_ns(self) -> int:
        """A log time: the last ``/clock`` time taken (sim time), or the wall clock."""
        return self._sim_time_ns if self.use_sim_time else time.time_ns()

    def _callback(self, topic: str):
        forward, now_ns = self.forwarder.forward, self.now_ns

        if topic == CLOCK_TOPIC and self.use_sim_time:
            def on_clock(data, info):
                self._sim_time_ns = clock_nanoseconds(data)
                forward(topic, data, self._sim_time_ns)
                if self.server is not None:
                    self.server.broadcast_time(self._sim_time_ns)
            return on_clock

        def on_message(data, info):
            forward(topic, data, now_ns())
        return on_message

    def _drop(self, topic: str) -> None:
        subscription = self._subscriptions.pop(topic)
        self._gone_since.pop(topic, None)
        take_messages([subscription], budget_s=float("inf"))     # what arrived before it went
        self.node.destroy_subscription(subscription)
        self.forwarder.unadvertise(topic)
        self.log(f"unadvertised '{topic}' (no publisher left)")

    def poll(self, executor) -> None:
        """One round: take every queued message, discover now and then, run the executor's timers."""
        take_messages(self._subscriptions.values())
        now = time.monotonic()
        if now >= self._next_discovery:
            self._next_discovery = now + max(self.discovery_period, EXECUTOR_PERIOD_S)
            self.discover()
            handle_ready(executor, budget_s=0.01)

    def run(self, executor, stopping: Callable[[], bool]) -> None:
        """Poll until ``stopping()``."""
        while not stopping():
            self.poll(executor)
            time.sleep(POLL_PERIOD_S)

    def close(self) -> None:
        for subscription in self._subscriptions.values():
            self.node.destroy_subscription(subscription)
        self._subscriptions.clear()
        self.forwarder.close()
