"""How the orchestrator takes its messages: by polling, without waking per message.

rclpy rebuilds its wait set on every wake-up (about 40 entities with 2 UAVs, 300 with 32), which cost
the orchestrator a whole core in lockstep. It takes every queued message directly each poll
(``take_messages``) and lets the executor run the timers, services and clients now and then
(``handle_ready``); the subscriptions queue (keep-all or 1000 deep) in between.
"""

from __future__ import annotations

import functools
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


#: messages taken from one subscription per visit of a round: a take that finds the queue empty costs as
#: much as one that finds a message (3.3 us), and one message a visit made most takes empty ones
TAKE_BATCH = 32


def take_messages(subscriptions, budget_s: float = HANDLE_BUDGET_S) -> int:
    """Take the queued messages of ``subscriptions`` and call each one's callback, directly (rcl take, as
    rclpy's executor does for one message), for at most ``budget_s``; the count taken.

    Round-robin, up to ``TAKE_BATCH`` messages per subscription a round, so that when the budget runs out
    every topic has been served alike: draining each in turn starved the last ones (the estimate among
    them) whenever messages came in faster than the budget allowed. No wait set is built: with ~100
    subscriptions (32 UAVs) rebuilding it for every round of ``handle_ready`` was a third of this
    process's CPU (py-spy). A subscription leaves the round at its first empty take."""
    message_only = _message_only()
    deadline = time.monotonic() + budget_s
    taken = 0
    pending = list(subscriptions)
    while pending:
        still = []
        for subscription in pending:
            if time.monotonic() >= deadline:
                return taken
            handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
            callback, only = subscription.callback, subscription._callback_type is message_only
            with handle:        # the subscription is not destroyed while it is taken from (nor by a callback)
                take = handle.take_message
                for _ in range(TAKE_BATCH):
                    item = take(msg_type, raw)
                    if item is None:
                        break
                    if only:
                        callback(item[0])
                    else:
                        callback(*item)
                    taken += 1
                else:
                    still.append(subscription)
        pending = still
    return taken


@functools.cache
def _message_only():
    from rclpy.subscription import Subscription

    return Subscription.CallbackType.MessageOnly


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
