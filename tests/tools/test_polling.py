"""The orchestrator's polling: every subscription served alike when messages come faster than the budget."""

from __future__ import annotations

from collections import deque

from rclpy.subscription import Subscription

from uavtrack_tools.polling import take_messages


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


def test_messages_are_taken_round_robin_until_every_queue_is_empty():
    taken = []
    subscriptions = [FakeSubscription("a", 3, taken), FakeSubscription("b", 1, taken), FakeSubscription("c", 2, taken)]
    assert take_messages(subscriptions, budget_s=60.0) == 6
    assert taken == ["a1", "b1", "c1", "a2", "c2", "a3"]
    assert take_messages(subscriptions, budget_s=60.0) == 0


def test_a_spent_budget_leaves_the_rest_queued():
    taken = []
    subscriptions = [FakeSubscription("a", 5, taken), FakeSubscription("b", 5, taken)]
    assert take_messages(subscriptions, budget_s=0.0) == 0 and taken == []
    assert take_messages(subscriptions, budget_s=60.0) == 10 and taken[:4] == ["a1", "b1", "a2", "b2"]
