"""How the orchestrator takes its messages: by polling, without waking per message.

rclpy rebuilds its wait set on every wake-up (about 40 entities with 2 UAVs, 300 with 32), which cost
the orchestrator a whole core in lockstep. It takes every queued message directly each poll
(``take_messages``) and lets the executor run the timers, services and clients now and then
(``handle_ready``); the subscriptions queue (keep-all or 1000 deep) in between.
"""

from __future__ import annotations

import time

#: the orchestrator's poll period: its subscriptions queue (keep-all or 1000 deep) while it sleeps
POLL_PERIOD_S = 0.01


#: at most this long in one ``handle_ready``: with many UAVs messages arrive faster than a round takes,
#: and the loop must still get back to supervising the children and noticing progress
HANDLE_BUDGET_S = 0.05


def handle_ready(executor, budget_s: float = HANDLE_BUDGET_S) -> None:
    """Run the callbacks of ``executor`` that are ready now, without waiting, for at most ``budget_s``.

    One round of rclpy's ``wait_for_ready_callbacks(timeout_sec=0)`` takes at most one message per
    subscription and then raises TimeoutException; rounds repeat until one finds nothing or the
    budget is spent (what is left waits in the subscriptions' queues for the next call)."""
    from rclpy.executors import TimeoutException

    deadline = time.monotonic() + budget_s
    handled = True
    while handled and time.monotonic() < deadline:
        handled = False
        try:
            while True:
                handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0.0)
                handler()
                handler.result()    # a callback's exception is raised here
                handled = True
        except TimeoutException:
            pass


def take_messages(subscriptions, budget_s: float = HANDLE_BUDGET_S) -> int:
    """Take the queued messages of ``subscriptions`` and call each one's callback, directly (rcl take, as
    rclpy's executor does for one message), for at most ``budget_s``; the count taken.

    Round-robin, one message per subscription a round, so that when the budget runs out every topic
    has been served alike: draining each in turn starved the last ones (the estimate among them)
    whenever messages came in faster than the budget allowed. No wait set is built: with ~100
    subscriptions (32 UAVs) rebuilding it for every round of ``handle_ready`` was a third of this
    process's CPU (py-spy)."""
    from rclpy.subscription import Subscription

    deadline = time.monotonic() + budget_s
    taken = 0
    pending = list(subscriptions)
    while pending:
        still = []
        for subscription in pending:
            if time.monotonic() >= deadline:
                return taken
            with subscription.handle:
                item = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if item is None:
                continue
            if subscription._callback_type is Subscription.CallbackType.MessageOnly:
                subscription.callback(item[0])
            else:
                subscription.callback(*item)
            taken += 1
            still.append(subscription)
        pending = still
    return taken


#: how often the executor runs the timers, services and clients (the subscriptions are taken directly)
EXECUTOR_PERIOD_S = 0.05


def polling_executor(context=None):
    """A SingleThreadedExecutor for ``handle_ready`` that leaves every subscription to ``take_messages``:
    none enters its wait set. Otherwise each ``handle_ready`` would also take, through rclpy's Task
    machinery, what had arrived since the last ``take_messages``: at N = 32 that was 46% of the
    orchestrator's samples (py-spy), most of them messages the direct take has at a tenth of the cost."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.subscription import Subscription

    class PollingExecutor(SingleThreadedExecutor):
        def can_execute(self, entity) -> bool:
            return not isinstance(entity, Subscription) and super().can_execute(entity)

    return PollingExecutor(context=context)
