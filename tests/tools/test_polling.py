"""The orchestrator's polling: every subscription served alike when messages come faster than the budget."""

from __future__ import annotations

from collections import deque

from rclpy.subscription import Subscription

from uavtrack_tools.ros import polling
from uavtrack_tools.ros.polling import take_messages


class FakeSubscription:
    """What ``take_messages`` uses of an rclpy Subscription: a handle that takes from a queue, a callback."""

    def __init__(self, name: str, count: int, taken: list):
        self.queue = deque(f"{name}{i}" for i in range(1, count + 1))
        self.msg_type, self.raw = object, True
        self._callback_type = Subscription.CallbackType.MessageOnly
        self.callback = taken.append
        self.handle = self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        return (self.queue.popleft(), None) if self.queue else None


def test_messages_are_taken_round_robin_until_every_queue_is_empty(monkeypatch):
    taken = []
    subscriptions = [FakeSubscription("a", 3, taken), FakeSubscription("b", 1, taken), FakeSubscription("c", 2, taken)]
    assert take_messages(subscriptions, budget_s=60.0) == 6
    assert taken == ["a1", "a2", "a3", "b1", "c1", "c2"]      # up to TAKE_BATCH a visit
    assert take_messages(subscriptions, budget_s=60.0) == 0
    monkeypatch.setattr(polling, "TAKE_BATCH", 1)
    taken.clear()
    subscriptions = [FakeSubscription("a", 3, taken), FakeSubscription("b", 1, taken), FakeSubscription("c", 2, taken)]
    assert take_messages(subscriptions, budget_s=60.0) == 6
    assert taken == ["a1", "b1", "c1", "a2", "c2", "a3"]


def test_a_spent_budget_leaves_the_rest_queued(monkeypatch):
    monkeypatch.setattr(polling, "TAKE_BATCH", 2)
    taken = []
    subscriptions = [FakeSubscription("a", 5, taken), FakeSubscription("b", 5, taken)]
    assert take_messages(subscriptions, budget_s=0.0) == 0 and taken == []
    assert take_messages(subscriptions, budget_s=60.0) == 10 and taken[:6] == ["a1", "a2", "b1", "b2", "a3", "a4"]


def test_the_polling_executor_runs_timers_and_leaves_subscriptions_to_the_poller(ros_env):
    """``handle_ready`` on a ``polling_executor`` fires a due timer but takes no message; ``take_messages``
    then has every one of them (none was taken by the executor on the way)."""
    import time

    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from uavtrack_tools.ros.polling import handle_ready, polling_executor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("poller", context=context)
    executor = polling_executor(context=context)
    try:
        executor.add_node(node)
        received, ticks = [], []
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, "/polled", lambda m: received.append(m.data), qos)
        publisher = node.create_publisher(String, "/polled", qos)
        node.create_timer(0.01, lambda: ticks.append(1))
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        for i in range(5):
            publisher.publish(String(data=str(i)))
        while len(ticks) < 3 and time.monotonic() < deadline:   # the messages arrive meanwhile
            handle_ready(executor, budget_s=0.05)
            time.sleep(0.01)
        assert len(ticks) >= 3 and received == []
        while len(received) < 5 and time.monotonic() < deadline:
            take_messages(node.subscriptions)
            time.sleep(0.01)
        assert received == [str(i) for i in range(5)]
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

