"""``uavtrack topic hz``: receive rate over a sliding window, printed like ``ros2 topic hz``."""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

from uavtrack_tools.ros.graph import wait_for_topic
from uavtrack_tools.ros.session import CommandFailed, RosSession


@dataclass
class RateStatistics:
    """Rate over the last ``window`` arrivals (intervals in seconds)."""

    rate: float
    min_interval: float
    max_interval: float
    std_dev: float
    window: int

    def format(self) -> str:
        return (f"average rate: {self.rate:.3f}\n"
                f"\tmin: {self.min_interval:.3f}s max: {self.max_interval:.3f}s "
                f"std dev: {self.std_dev:.5f}s window: {self.window}")


class RateMeter:
    """Arrival times (monotonic seconds) in a window of ``window`` messages."""

    def __init__(self, window: int = 10000):
        self.arrivals: deque[float] = deque(maxlen=window + 1)

    def tick(self, now: float | None = None) -> None:
        self.arrivals.append(time.monotonic() if now is None else now)

    def statistics(self) -> RateStatistics | None:
        if len(self.arrivals) < 2:
            return None
        times = list(self.arrivals)
        intervals = [b - a for a, b in zip(times, times[1:])]
        mean = sum(intervals) / len(intervals)
        std_dev = math.sqrt(sum((x - mean) ** 2 for x in intervals) / len(intervals))
        return RateStatistics(1.0 / mean if mean > 0 else float("inf"), min(intervals), max(intervals),
                              std_dev, len(times))


def hz(session: RosSession, topic: str, window: int, duration: float | None,
       discovery_timeout: float = 5.0) -> int:
    """Print the rate every second until Ctrl-C or ``duration``; 1 if fewer than 2 messages arrived."""
    from uavtrack_tools.ros.msgdefs import message_class
    from uavtrack_tools.ros.qos import adapted_subscription_qos

    node = session.node
    types = wait_for_topic(session, topic, discovery_timeout, need_publisher=True)
    qos = adapted_subscription_qos([p.qos_profile for p in node.get_publishers_info_by_topic(topic)], depth=100)
    meter = RateMeter(window)
    node.create_subscription(message_class(types[0]), topic, lambda data: meter.tick(), qos, raw=True)
    last: RateStatistics | None = None

    def report() -> None:
        nonlocal last
        stats = meter.statistics()
        if stats is not None:
            last = stats
            print(stats.format(), flush=True)
        else:
            print("no new messages", flush=True)

    session.spin_reporting(report, duration)
    if last is None and (meter.statistics() is None):
        if session.stopping:
            return 0
        raise CommandFailed(f"fewer than 2 messages on '{topic}' in {duration:g} s")
    if last is None:
        print(meter.statistics().format(), flush=True)
    return 0
