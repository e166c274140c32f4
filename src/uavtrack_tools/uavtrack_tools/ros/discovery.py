"""Following the topics of a running graph with raw subscriptions: what the bag recorder and the live
Foxglove server share.

``new_topics`` lists the topics that have appeared with a publisher (one type each), ``raw_subscription``
subscribes to one with the QoS adapted to its publishers' offers (``bag.qos.adapted_subscription_qos``:
reliable and transient-local when every publisher is, so latched samples arrive) and hands the callback
the CDR bytes and the message info, never a decoded message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Container


def is_hidden(topic: str) -> bool:
    """A hidden topic has a name part starting with ``_`` (ros2cli's convention)."""
    return any(part.startswith("_") for part in topic.split("/") if part)


@dataclass(frozen=True)
class NewTopic:
    """A topic seen in the graph: its one type and its publishers (``reason`` set: it cannot be followed)."""

    name: str
    type_name: str | None
    publishers: tuple = ()
    reason: str | None = None


def new_topics(node, known: Container[str], wanted: Callable[[str], bool]) -> list[NewTopic]:
    """Every wanted topic not in ``known`` that has a publisher now; a topic with several types comes back
    with a ``reason`` (it cannot be subscribed to with one type)."""
    found = []
    for topic, types in node.get_topic_names_and_types():
        if topic in known or not wanted(topic):
            continue
        if len(types) != 1:
            found.append(NewTopic(topic, None, reason=f"it has {len(types)} types {types}"))
            continue
        publishers = node.get_publishers_info_by_topic(topic)
        if publishers:
            found.append(NewTopic(topic, types[0], tuple(publishers)))
    return found


def type_hash(endpoints) -> str:
    """The RIHS type hash string of the first endpoint ('' when unknown), as rosbag2 stores it."""
    if not endpoints:
        return ""
    text = str(endpoints[0].topic_type_hash)
    return "" if text == "INVALID" else text


def raw_subscription(node, topic: str, type_name: str, offered_qos, callback, depth: int | None = 1000):
    """A raw subscription to ``topic`` whose QoS matches every profile in ``offered_qos``;
    ``callback(data: bytes, info: dict)``. Raises ``UnknownMessageType`` for a type not installed here."""
    from uavtrack_msgs_py import endpoints
    from uavtrack_tools.ros.msgdefs import message_class
    from uavtrack_tools.ros.qos import adapted_subscription_qos

    qos = adapted_subscription_qos(list(offered_qos), depth=depth)    # compatible by construction
    return endpoints.subscription(node, message_class(type_name), topic, callback, qos, raw=True), qos


def publishers_left(node, topic: str) -> int:
    """How many publishers ``topic`` has now (0: the topic has gone, though subscriptions may remain)."""
    return len(node.get_publishers_info_by_topic(topic))
