"""Record topics of a running ROS 2 graph into a bag, from inside an existing rclpy node.

Subscriptions are raw (CDR bytes are stored, never decoded). A timer polls the graph
every ``discovery_period`` and subscribes to each new matching topic once it has a
publisher, with reliability/durability adapted to the publishers' offers (so latched
messages of transient_local publishers are captured). Log time is the node's clock at
reception (sim time when the node has ``use_sim_time``); publish time is the DDS source
timestamp from the message info, as rosbag2 records ``send_timestamp``.

Topics known in advance (``expect``) are subscribed as soon as the recording starts,
with the QoS their publishers will offer, before any publisher exists: matching then
overlaps the publishers' own start-up (subscribing only once a publisher was
discovered cost 8 s of matching at start-up with 32 UAVs). Such a topic's channel is
registered with its first message, with the offers of the publishers discovered by then.

The hot path is a take and an append: each message's bytes, log and publish time are queued and written in
batches (``BagWriter.write_batch``: one lock, no per-message object) of ``PENDING_LIMIT`` messages, at every
``write_pending()`` and before every flush, so a flushed bag holds every message taken before the flush.
``uavtrack bag record`` and ``run_system`` take the messages by polling (``ros.polling``), not through an
executor that rebuilds its wait set for every message.
"""

from __future__ import annotations

import re
import time
from typing import Callable, Iterable

from rclpy.clock import Clock, ClockType

from uavtrack_tools.bag.storage import DEFAULT_STORAGE, BagStorage
from uavtrack_tools.bag.writer import BagWriter
from uavtrack_tools.ros.discovery import is_hidden, new_topics, raw_subscription, type_hash
from uavtrack_tools.ros.msgdefs import UnknownMessageType
from uavtrack_tools.ros.qos import profile_to_dict

#: messages taken and not yet written: at most this many before they are written in one batch
PENDING_LIMIT = 512


class BagRecorder:
    """Records ``topics`` (None: every topic) into ``output_dir`` using ``node``.

    ``start()`` opens the bag and begins discovery; the node's executor must spin for
    messages to arrive. ``stop()`` destroys the subscriptions and finalises the bag.
    ``counts`` maps each subscribed topic to the number of messages written.
    ``queue_depth=None`` subscribes keep_all to reliable topics (lossless; a slow recorder
    slows reliable publishers down) and keep_last(1000) to best-effort ones.
    ``custom_data`` (str -> str) is stored in the bag (metadata.yaml and an MCAP Metadata record).
    ``storage`` (``storage.BagStorage``): the MCAP writer's options and the split limits.
    """

    def __init__(self, node, output_dir, topics: Iterable[str] | None = None,
                 exclude: str | None = None, include_hidden: bool = False,
                 discovery_period: float = 0.1, flush_period: float = 0.5,
                 storage: BagStorage = DEFAULT_STORAGE, queue_depth: int | None = None,
                 on_subscribed: Callable[[str, str, object], None] | None = None,
                 custom_data: dict[str, str] | None = None):
        self.node = node
        self.custom_data = custom_data
        self.output_dir = output_dir
        self.topics = None if topics is None else {self._absolute(t) for t in topics}
        self.exclude = re.compile(exclude) if exclude else None
        self.include_hidden = include_hidden
        self.discovery_period = discovery_period
        self.flush_period = flush_period
        self.storage = storage
        self.queue_depth = queue_depth
        self.on_subscribed = on_subscribed
        self.writer: BagWriter | None = None
        self._subscriptions: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._listeners: dict[str, list[Callable[[bytes], None]]] = {}
        self._timer = None
        self._last_flush = 0.0
        self._expected: dict[str, tuple[str, object]] = {}
        self._pending: list[tuple[str, bytes, int, int | None]] = []   # (topic, data, log ns, publish ns)
        self._stop_reported = False

    def _absolute(self, topic: str) -> str:
        return topic if topic.startswith("/") else f"/{topic}"

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far (every message taken), per subscribed topic."""
        if self.writer is None:
            return {}
        self.write_pending()
        return {name: record.message_count for name, record in self.writer.topics.items()}

    @property
    def subscribed_topics(self) -> list[str]:
        return sorted(self._subscriptions)

    def start(self) -> "BagRecorder":
        self.writer = BagWriter(self.output_dir, self.storage, custom_data=self.custom_data)
        self._last_flush = time.monotonic()
        for topic, (type_name, profile) in self._expected.items():
            self._subscribe_expected(topic, type_name, profile)
        self.discover()
        # steady time: with use_sim_time a node-clock timer would not fire until /clock moves
        self._timer = self.node.create_timer(self.discovery_period, self._tick,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        return self

    def expect(self, topic: str, type_name: str, offered_qos) -> None:
        """Subscribe to ``topic`` (of ``type_name``, whose publishers offer ``offered_qos``) as soon as
        the recording starts, without waiting for a publisher to be discovered."""
        self._expected[self._absolute(topic)] = (type_name, offered_qos)
        if self.writer is not None:
            self._subscribe_expected(self._absolute(topic), type_name, offered_qos)

    def _subscribe_expected(self, topic: str, type_name: str, offered_qos) -> None:
        if topic in self._subscriptions:
            return
        write = self._writer_callback(topic)
        registered = []

        def on_message(data, info):
            if not registered:   # the channel, with the offers of the publishers discovered by now
                publishers = self.node.get_publishers_info_by_topic(topic)
                offered = [profile_to_dict(p.qos_profile) for p in publishers] or [profile_to_dict(offered_qos)]
                own = self.node.get_subscriptions_info_by_topic(topic)
                self.writer.add_topic(topic, type_name, offered, type_hash(publishers or own))
                registered.append(True)
            write(data, info)

        self._subscriptions[topic], qos = raw_subscription(self.node, topic, type_name, [offered_qos], on_message,
                                                           depth=self.queue_depth)
        if self.on_subscribed is not None:
            self.on_subscribed(topic, type_name, qos)

    def listen(self, topic: str, callback: Callable[[bytes], None]) -> None:
        """Also hand every recorded message of ``topic`` (its CDR bytes) to ``callback`` as it is taken: one
        subscription serves the bag and a live consumer."""
        self._listeners.setdefault(self._absolute(topic), []).append(callback)

    def matched_publishers(self, topic: str) -> int:
        """Publishers matched with this recorder's subscription to ``topic`` (0: not subscribed)."""
        subscription = self._subscriptions.get(self._absolute(topic))
        return 0 if subscription is None else subscription.get_publisher_count()

    def _wanted(self, topic: str) -> bool:
        if self.topics is not None:
            return topic in self.topics
        if not self.include_hidden and is_hidden(topic):
            return False
        return not (self.exclude and self.exclude.search(topic))

    def _report_stop(self) -> bool:
        """Whether the writer has stopped itself (a full file system); logged once, with the recovery."""
        if self.writer is None or self.writer.stopped is None:
            return False
        if not self._stop_reported:
            self._stop_reported = True
            self.node.get_logger().error(f"recording stopped: {self.writer.stopped}; the bag keeps what was "
                                         f"written (uavtrack bag reindex {self.output_dir})")
        return True

    def _tick(self) -> None:
        if self._report_stop():
            if self._timer is not None:
                self.node.destroy_timer(self._timer)
                self._timer = None
            return
        self.discover()
        now = time.monotonic()
        if now - self._last_flush >= self.flush_period:
            self._last_flush = now
            self.write_pending()
            self.writer.flush()

    def write_pending(self) -> None:
        """Write the messages taken so far into the bag (in the order they were taken)."""
        pending = self._pending
        if pending and self.writer is not None:
            try:
                self.writer.write_batch(pending)
            finally:
                pending.clear()

    def discover(self) -> None:
        """Subscribe to every wanted topic that has appeared with a publisher since the last call."""
        if self.writer is None or self.writer.closed:
            return
        known = self._subscriptions.keys() | self._skipped
        for topic in new_topics(self.node, known, self._wanted):
            if topic.reason:
                self._skip(topic.name, topic.reason)
            else:
                self._subscribe(topic.name, topic.type_name, topic.publishers)

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.node.get_logger().warning(f"not recording '{topic}': {reason}")

    def _subscribe(self, topic: str, type_name: str, publishers) -> None:
        try:
            self._subscriptions[topic], qos = raw_subscription(
                self.node, topic, type_name, [p.qos_profile for p in publishers], self._writer_callback(topic),
                depth=self.queue_depth)
        except UnknownMessageType as error:
            self._skip(topic, str(error))
            return
        self.writer.add_topic(topic, type_name, [profile_to_dict(p.qos_profile) for p in publishers],
                              type_hash(publishers))
        if self.on_subscribed is not None:
            self.on_subscribed(topic, type_name, qos)

    def _writer_callback(self, topic: str):
        # the node's clock (sim time with use_sim_time), read without building an rclpy Time for every
        # message: Clock.now() took 7 us against 1.9 us (a tenth of the orchestrator's samples at N = 32)
        now = self.node.get_clock().handle.get_now
        pending = self._pending
        append = pending.append
        write_pending = self.write_pending
        listeners = self._listeners.setdefault(topic, [])

        def on_message(data, info):
            append((topic, data, now().nanoseconds, info.get("source_timestamp") or None if type(info) is dict else None))
            if len(pending) >= PENDING_LIMIT:
                write_pending()
            for listener in listeners:
                listener(data)

        return on_message

    def drain(self) -> int:
        """Write every message already delivered to a subscription but not yet taken by the executor."""
        from uavtrack_tools.ros.polling import take_messages

        taken = take_messages(self._subscriptions.values(), budget_s=float("inf"))
        self.write_pending()
        return taken

    def finish(self):
        """Stop recording, record what is queued, finalise the bag; returns its BagSummary (idempotent).
        The subscriptions stay (``stop`` destroys them): should their destruction hang in the middleware,
        the bag is finished already."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        if self.writer is None:
            return None
        if not self.writer.closed:
            self.drain()
        summary = self.writer.close()
        self._report_stop()          # the last batches, written here, can be the ones that met the full disk
        return summary

    def stop(self):
        """``finish``, then destroy the subscriptions; the bag's BagSummary (idempotent)."""
        summary = self.finish()
        for subscription in self._subscriptions.values():
            self.node.destroy_subscription(subscription)
        self._subscriptions.clear()
        return summary
