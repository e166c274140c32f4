"""``uavtrack bag play``: a bag's serialized messages published onto the graph, as ``ros2 bag play``.

The CDR bytes are published as they were recorded (raw publishers, nothing is decoded or
re-encoded), each topic with the QoS its publishers offered (``playlist.load_playlist``), in
log-time order with the recorded spacing divided by ``rate``. ``clock_hz`` > 0 also publishes
``/clock`` from the played time that often (the bag's own ``/clock`` is then not played: two
time sources would fight). Extensions over ros2 bag play: ``wait_for_subscribers`` holds the
start until every topic with messages has that many matched subscriptions (as ``ros2 topic pub
-w``), and at the end the player waits (at most ``wait_for_acked_s``) until every reliable
subscriber has acknowledged every message, so exiting loses nothing in flight.
"""

from __future__ import annotations

import itertools
import sys
import time
from dataclasses import dataclass

from uavtrack_tools.bag.playlist import NS_PER_S, Playlist, bag_time_ns, wall_offset_s
from uavtrack_tools.bag.reader import iter_raw_messages

#: longest single wait, so SIGINT (which only sets ``session.stopping``) is noticed at once
_SLICE_S = 0.05


@dataclass
class PlayOptions:
    rate: float = 1.0
    clock_hz: float = 0.0
    start_offset_s: float = 0.0
    loop: bool = False
    delay_s: float = 0.0
    wait_for_subscribers: int = 0
    wait_for_acked_s: float = 5.0


@dataclass
class PlayResult:
    published: int
    loops: int
    interrupted: bool
    unacknowledged: list[str]


def _warn(text: str) -> None:
    print(f"[WARN] [uavtrack bag play]: {text}", file=sys.stderr, flush=True)


class BagPlayer:
    """Publishes ``playlist`` from ``session.node`` (a ``RosSession``) with ``options``."""

    def __init__(self, session, playlist: Playlist, options: PlayOptions):
        from rclpy.qos import ReliabilityPolicy

        self.session = session
        self.playlist = playlist
        self.options = options
        self.origin_ns = playlist.start_ns + int(round(options.start_offset_s * NS_PER_S))
        node = session.node
        self.publishers = {}
        for topic in playlist.topics:
            if topic.warning:
                _warn(f"topic '{topic.name}': {topic.warning}")
            self.publishers[topic.name] = node.create_publisher(topic.msg_class, topic.name, topic.qos)
            self._check_type_hash(topic)
        self.reliable = [t.name for t in playlist.topics if t.qos.reliability == ReliabilityPolicy.RELIABLE]
        self.clock_publisher = None
        if options.clock_hz > 0:
            from rosgraph_msgs.msg import Clock

            from uavtrack_msgs_py import qos, topics

            self.clock_publisher = node.create_publisher(Clock, topics.CLOCK, qos.of_topic(topics.CLOCK))
            self._clock_message = Clock()

    def _check_type_hash(self, topic) -> None:
        """Warn when the installed definition of a type differs from the one the bag was recorded with."""
        if not topic.type_description_hash:
            return
        own = self.session.node.get_publishers_info_by_topic(topic.name)
        installed = {str(info.topic_type_hash) for info in own if info.node_name == self.session.node.get_name()}
        if installed and topic.type_description_hash not in installed:
            _warn(f"topic '{topic.name}': the installed {topic.type} ({sorted(installed)[0]}) differs from the "
                  f"recorded one ({topic.type_description_hash}); subscribers may not decode the messages")

    # -- waiting -----------------------------------------------------------------------------
    def _sleep_until(self, deadline: float, clock_start: float | None) -> bool:
        """Wait until monotonic ``deadline``, publishing /clock on time; False if a stop was requested."""
        while not self.session.stopping:
            now = time.monotonic()
            if clock_start is not None:
                self._tick_clock(clock_start, now)
            if now >= deadline:
                return True
            wait = deadline - now
            if clock_start is not None:
                wait = min(wait, max(0.0, self._next_tick - now))
            time.sleep(min(wait, _SLICE_S))
        return False

    def _tick_clock(self, clock_start: float, now: float) -> None:
        if self.clock_publisher is None or now < self._next_tick:
            return
        stamp = bag_time_ns(self.origin_ns, now - clock_start, self.options.rate)
        self._clock_message.clock.sec, self._clock_message.clock.nanosec = divmod(stamp, NS_PER_S)
        self.clock_publisher.publish(self._clock_message)
        period = 1.0 / self.options.clock_hz
        self._next_tick += period * max(1, int((now - self._next_tick) / period) + 1)

    def wait_for_subscribers(self) -> bool:
        """Hold until every topic with messages (and /clock, if published) has ``wait_for_subscribers``
        matched subscriptions."""
        wanted = self.options.wait_for_subscribers
        publishers = [self.publishers[t.name] for t in self.playlist.topics if t.message_count > 0]
        if self.clock_publisher is not None:
            publishers.append(self.clock_publisher)
        if wanted <= 0 or not publishers:
            return True
        print(f"Waiting for at least {wanted} matching subscription(s) on each of {len(publishers)} topics...",
              flush=True)
        while not self.session.stopping:
            if all(p.get_subscription_count() >= wanted for p in publishers):
                return True
            self.session.spin_once(_SLICE_S)
        return False

    def wait_for_acknowledgements(self) -> list[str]:
        """Wait at most ``wait_for_acked_s`` for every reliable subscriber to acknowledge all, the ticks of
        ``/clock`` (``--clock``) too: a publisher whose process exits may take unacknowledged samples
        with it. Returns the topics still unacknowledged."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + self.options.wait_for_acked_s
        waiting = {name: self.publishers[name] for name in self.reliable}
        if self.clock_publisher is not None:
            waiting[self.clock_publisher.topic_name] = self.clock_publisher
        pending = list(waiting)
        while pending and not self.session.stopping and time.monotonic() < deadline:
            pending = [n for n in pending if not waiting[n].wait_for_all_acked(Duration(seconds=_SLICE_S))]
        return pending

    # -- playing -----------------------------------------------------------------------------
    def play_once(self) -> tuple[int, bool]:
        """One pass over the bag; (messages published, completed without a stop request)."""
        options = self.options
        if options.delay_s > 0 and not self._sleep_until(time.monotonic() + options.delay_s, None):
            return 0, False
        publishers = self.publishers
        messages = iter_raw_messages(self.playlist.bag_dir, topics=list(publishers), start_ns=self.origin_ns)
        first = next(messages, None)   # the file is opened and the first chunk read before the clock starts
        start = time.monotonic()
        self._next_tick = start
        clock_start = start if self.clock_publisher is not None else None
        published = 0
        for message in itertools.chain([first] if first is not None else [], messages):
            due = start + wall_offset_s(message.log_time_ns, self.origin_ns, options.rate)
            if time.monotonic() < due or clock_start is not None:
                if not self._sleep_until(due, clock_start):
                    return published, False
            elif self.session.stopping:
                return published, False
            publishers[message.topic].publish(bytes(message.message))
            published += 1
        return published, True

    def play(self) -> PlayResult:
        loops, total = 0, 0
        if not self.wait_for_subscribers():
            return PlayResult(0, 0, True, [])
        while True:
            published, completed = self.play_once()
            total += published
            loops += completed
            if not completed or not self.options.loop or published == 0:
                break
        interrupted = self.session.stopping
        pending = [] if interrupted else self.wait_for_acknowledgements()
        return PlayResult(total, loops, interrupted, pending)
