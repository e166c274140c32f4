"""``uavtrack topic bw``: the received bandwidth of a topic over a window of messages, as ``ros2 topic bw``.

Every second: ``<bw>/s from <n> messages`` and ``\\tMessage size mean: <m> min: <a> max: <b>``, all
four in one unit (B below 1000 B/s, KB below 1e6, else MB; 1 KB = 1000 B), the size being that
of the serialized (CDR) message. The rate is the window's bytes over the time from its first
arrival to now. The subscription follows the publishers' reliability but is volatile, so a
transient-local topic's stored backlog does not count as traffic.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

from uavtrack_tools.ros.graph import wait_for_topic
from uavtrack_tools.ros.session import CommandFailed, RosSession


@dataclass
class Bandwidth:
    bytes_per_s: float
    count: int
    mean: float
    smallest: int
    largest: int

    def format(self) -> str:
        if self.bytes_per_s < 1000:
            unit, scale, digits = "B", 1.0, 0
        elif self.bytes_per_s < 1_000_000:
            unit, scale, digits = "KB", 1000.0, 2
        else:
            unit, scale, digits = "MB", 1_000_000.0, 2

        def text(value: float) -> str:
            return f"{value / scale:.{digits}f} {unit}"

        return (f"{text(self.bytes_per_s)}/s from {self.count} messages\n"
                f"\tMessage size mean: {text(self.mean)} min: {text(self.smallest)} max: {text(self.largest)}")


class BandwidthMeter:
    """Arrival times (monotonic s) and sizes (bytes) of the last ``window`` messages."""

    def __init__(self, window: int = 100):
        self.arrivals: deque[tuple[float, int]] = deque(maxlen=window)

    def add(self, size: int, now: float | None = None) -> None:
        self.arrivals.append((time.monotonic() if now is None else now, size))

    def bandwidth(self, now: float | None = None) -> Bandwidth | None:
        if len(self.arrivals) < 2:
            return None
        now = time.monotonic() if now is None else now
        elapsed = now - self.arrivals[0][0]
        if elapsed <= 0:
            return None
        sizes = [size for _, size in self.arrivals]
        return Bandwidth(sum(sizes) / elapsed, len(sizes), sum(sizes) / len(sizes), min(sizes), max(sizes))


def bw(session: RosSession, topic: str, window: int, duration: float | None, discovery_timeout: float = 5.0) -> int:
    """Print the bandwidth every second until Ctrl-C or ``duration``; 1 if fewer than 2 messages arrived."""
    from rclpy.qos import DurabilityPolicy

    from uavtrack_tools.ros.msgdefs import message_class
    from uavtrack_tools.ros.qos import adapted_subscription_qos

    node = session.node
    types = wait_for_topic(session, topic, discovery_timeout, need_publisher=True)
    qos = adapted_subscription_qos([p.qos_profile for p in node.get_publishers_info_by_topic(topic)], depth=100)
    qos.durability = DurabilityPolicy.VOLATILE
    meter = BandwidthMeter(window)
    node.create_subscription(message_class(types[0]), topic, lambda data: meter.add(len(data)), qos, raw=True)
    print(f"Subscribed to [{topic}]", flush=True)
    reported = False

    def report() -> None:
        nonlocal reported
        value = meter.bandwidth()
        if value is not None:
            reported = True
            print(value.format(), flush=True)

    session.spin_reporting(report, duration)
    if not reported and not session.stopping:
        raise CommandFailed(f"fewer than 2 messages on '{topic}' in {duration:g} s")
    return 0
