"""How the graph's nodes create their publishers and subscriptions: without rclpy's default event handlers.

rclpy gives every publisher and subscription two QoS event handlers by default (incompatible QoS,
incompatible type: a logger warning each). SingleThreadedExecutor rebuilds its wait set on every
wake-up with each of them in it, and then tests each node's handlers for membership in a list of
all of them: a cost that grows with the square of their number. A fleet process of 32 UAV nodes
had about 450 of them; py-spy on a 32-UAV lockstep run put 53% of the fleet's CPU and 42% of the
base's in ``wait_for_ready_callbacks``, 12% of the fleet's in that membership test alone.

What is lost is rclpy's warning when an endpoint of another program offers or requests QoS
incompatible with ours. Among uavtrack's own endpoints it cannot happen (every profile is
``qos.of_topic``'s), and an endpoint that does not match is what the orchestrator already waits
for and names at start-up ("the graph did not become complete"); the other program's own
handlers, ``ros2 topic echo``'s for example, still warn on its side.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks


def publisher(node, msg_type, topic: str, profile):
    """``node.create_publisher`` with no default event handlers; a lifecycle node's is a lifecycle
    publisher (quiet unless the node is active)."""
    create = getattr(node, "create_lifecycle_publisher", node.create_publisher)
    return create(msg_type, topic, profile, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def subscription(node, msg_type, topic: str, callback, profile, **kwargs):
    """``node.create_subscription`` with no default event handlers (``kwargs``: ``raw`` and the like); a
    managed node's is destroyed at its cleanup (``lifecycle.ManagedNode.built_subscriptions``)."""
    created = node.create_subscription(msg_type, topic, callback, profile,
                                       event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
                                       **kwargs)
    built = getattr(node, "built_subscriptions", None)
    if built is not None:
        built.append(created)
    return created
