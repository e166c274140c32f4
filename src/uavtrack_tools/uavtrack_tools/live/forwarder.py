"""The Foxglove side of ``uavtrack live``: one channel per ROS topic, CDR bytes passed through.

A channel carries message encoding ``cdr`` and a ``ros2msg`` schema holding the type's full definition
text (``bag.msgdefs.schema_text``: the same text a bag's schema carries), as foxglove_bridge offers it.

foxglove-sdk latches nothing, so transient-local topics are latched here: each keeps its last ``depth``
samples (by default 100, what a late-joining subscriber to one of uavtrack's transient-local topics
receives; the latest sample last). A viewer that subscribes gets them at once, to its own sink (``sink_id``), and
every later message after them: messages go to each subscribed viewer's sink, and one lock orders the
replay before the next live message, so a viewer sees no sample twice and misses none.
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field

from uavtrack_tools.ros.msgdefs import full_type_name, schema_text

MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"


@dataclass
class Forwarded:
    """One advertised topic: its channel, latched samples (None: volatile) and the viewers subscribed."""

    channel: object
    latched: collections.deque | None
    sinks: set[int] = field(default_factory=set)
    count: int = 0


class LiveForwarder:
    """Channels of ``context`` (a ``foxglove.Context``) for ROS topics; thread-safe (the server calls
    ``on_subscribe``/``on_unsubscribe`` from its own thread)."""

    def __init__(self, context):
        self.context = context
        self._topics: dict[str, Forwarded] = {}
        self._by_channel: dict[int, Forwarded] = {}
        self._lock = threading.Lock()
        #: messages forwarded per topic since the start (over every advertisement of it)
        self.forwarded: collections.Counter = collections.Counter()

    @property
    def topics(self) -> list[str]:
        with self._lock:
            return sorted(self._topics)

    def counts(self) -> dict[str, int]:
        """Messages forwarded so far, per advertised topic."""
        with self._lock:
            return {topic: entry.count for topic, entry in self._topics.items()}

    def advertise(self, topic: str, type_name: str, latched_depth: int = 0) -> None:
        """Open the channel of ``topic`` (type ``pkg/msg/Name``); ``latched_depth`` > 0 keeps that many
        samples for late viewers. Raises ``UnknownMessageType`` when the definition cannot be found."""
        from foxglove import Channel, Schema

        name = full_type_name(type_name)
        schema = Schema(name=name, encoding=SCHEMA_ENCODING, data=schema_text(name).encode())
        with self._lock:
            if topic in self._topics:
                return
            channel = Channel(topic, message_encoding=MESSAGE_ENCODING, schema=schema, context=self.context)
            entry = Forwarded(channel, collections.deque(maxlen=latched_depth) if latched_depth > 0 else None)
            self._topics[topic] = entry
            self._by_channel[channel.id()] = entry

    def forward(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one message (its CDR bytes) to every viewer subscribed to ``topic``, and latch it."""
        with self._lock:
            entry = self._topics.get(topic)
            if entry is None:
                return
            entry.count += 1
            self.forwarded[topic] += 1
            if entry.latched is not None:
                entry.latched.append((data, log_time_ns))
            for sink in entry.sinks:
                entry.channel.log(data, log_time=log_time_ns, sink_id=sink)

    def unadvertise(self, topic: str) -> None:
        """Close the channel of ``topic`` (viewers get an unadvertise) and forget its samples."""
        with self._lock:
            entry = self._topics.pop(topic, None)
            if entry is None:
                return
            self._by_channel.pop(entry.channel.id(), None)
        entry.channel.close()     # outside the lock: the SDK calls on_unsubscribe from inside close()

    def on_subscribe(self, client_id: int, channel_id: int) -> None:
        """A viewer subscribed: its latched samples first, then every new message."""
        with self._lock:
            entry = self._by_channel.get(channel_id)
            if entry is None or client_id in entry.sinks:
                return
            for data, log_time_ns in entry.latched or ():
                entry.channel.log(data, log_time=log_time_ns, sink_id=client_id)
            entry.sinks.add(client_id)

    def on_unsubscribe(self, client_id: int, channel_id: int) -> None:
        with self._lock:
            entry = self._by_channel.get(channel_id)
            if entry is not None:
                entry.sinks.discard(client_id)

    def close(self) -> None:
        for topic in self.topics:
            self.unadvertise(topic)


#: messages queued per viewer before the oldest is dropped (foxglove-sdk's default is 1024): room for a
#: new viewer's latched samples of every topic (100 each) on top of the live stream
MESSAGE_BACKLOG = 16384


def open_server(forwarder: LiveForwarder, host: str, port: int, sim_time: bool):
    """Start the WebSocket server of ``forwarder``'s context (raises the SDK's error if it cannot bind);
    with ``sim_time`` it advertises the ``time`` capability (``broadcast_time`` from /clock)."""
    import foxglove
    from foxglove.websocket import Capability

    return foxglove.start_server(name="uavtrack", host=host, port=port, context=forwarder.context,
                                 capabilities=[Capability.Time] if sim_time else [],
                                 server_listener=server_listener(forwarder), message_backlog_size=MESSAGE_BACKLOG)


def server_listener(forwarder: LiveForwarder):
    """A ``foxglove.websocket.ServerListener`` that tells ``forwarder`` who subscribes to what."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            forwarder.on_subscribe(client.id, channel.id)

        def on_unsubscribe(self, client, channel) -> None:
            forwarder.on_unsubscribe(client.id, channel.id)

    return Listener()
