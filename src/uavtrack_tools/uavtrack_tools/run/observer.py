"""The orchestrator's own view of the run: its rclpy node (on sim time), the recorder, the monitor and
the collector that rebuilds the run from the messages, taken by polling (``ros.polling``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from uavtrack_msgs_py import qos as ros_qos
from uavtrack_msgs_py import topics as ros_topics
from uavtrack_tools.ros.polling import EXECUTOR_PERIOD_S, POLL_PERIOD_S, handle_ready, polling_executor, take_messages
from uavtrack_tools.run.failures import Interrupted

#: at most this long catching up with every queued message before a node death is handled
DRAIN_TIMEOUT_S = 5.0
#: how often the run's recorder looks for topics beyond those it expects (the contract's and rcl's own are
#: subscribed before any node starts): a graph query every 0.1 s, over ~200 topics at N = 32, was 9% of
#: this process's samples (py-spy)
RECORDER_DISCOVERY_PERIOD_S = 1.0


def open_node():
    """rclpy started (this process handles its own signals) and the node ``run_system`` on sim time."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    return Node("run_system", parameter_overrides=[Parameter("use_sim_time", value=True)])


def run_recorder(node, scenario, run_dir: Path, params_file: Path, storage=None, managed_nodes=()):
    """The run's recorder into ``run_dir/bag``, not yet started: the scenario, controller and seed in the bag
    (the bag alone suffices to analyse the run), the contract's and rcl's topics, and the transition events
    of ``managed_nodes`` (every lifecycle transition of the run), subscribed before any node starts, so that
    matching overlaps their start-up; ``storage``: the bag's ``BagStorage`` (None: the defaults)."""
    from uavtrack_tools.bag import BagRecorder
    from uavtrack_tools.bag.storage import DEFAULT_STORAGE

    custom = {"uavtrack.scenario": params_file.read_text(), "uavtrack.controller": scenario.controller,
              "uavtrack.seed": str(scenario.seed)}
    recorder = BagRecorder(node, run_dir / "bag", discovery_period=RECORDER_DISCOVERY_PERIOD_S, custom_data=custom,
                           storage=storage or DEFAULT_STORAGE)
    for name, type_name in ros_topics.of_scenario(scenario).items():
        recorder.expect(name, type_name, ros_qos.of_topic(name))
    for name, (type_name, offered) in ros_qos.ROS_TOPICS.items():
        recorder.expect(name, type_name, offered)
    for name in managed_nodes:
        recorder.expect(ros_topics.transition_event(name), ros_topics.TRANSITION_EVENT_TYPE, ros_qos.TRANSITION_EVENT)
    return recorder


class Observer:
    """Polls this process's node: every queued message taken each poll, timers and services every
    ``EXECUTOR_PERIOD_S``; ``Interrupted`` once a signal has been recorded in ``signals``."""

    def __init__(self, node, signals: list[str]):
        self.node, self.signals = node, signals
        self.executor = polling_executor()       # the subscriptions are taken by poll()
        self.executor.add_node(node)
        self.executor_due = 0.0

    def check_signals(self) -> None:
        if self.signals:
            raise Interrupted(self.signals[0])

    def poll(self, period: float = POLL_PERIOD_S, urgent: bool = False) -> None:
        """Take every queued message, run the timers, services and clients when due (``urgent``: now, for
        the lifecycle's answers during start-up and shutdown), sleep ``period``."""
        take_messages(self.node.subscriptions)
        now = time.monotonic()
        if urgent or now >= self.executor_due:
            self.executor_due = now + EXECUTOR_PERIOD_S
            handle_ready(self.executor, budget_s=0.01)
        if not self.signals:
            time.sleep(period)
        self.check_signals()

    def drain(self, timeout_s: float = DRAIN_TIMEOUT_S) -> None:
        """Take every queued message, unbudgeted, until none is left (at most ``timeout_s``): the view of
        the run is then current (the polls' budget lets it fall behind a fast loop on a loaded machine)."""
        deadline = time.monotonic() + timeout_s
        while take_messages(self.node.subscriptions, budget_s=max(0.0, deadline - time.monotonic())):
            if time.monotonic() >= deadline:
                break

    def close(self) -> None:
        """The executor shut down (it releases the node's handles its wait generator holds), the node destroyed."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def finish_recorder(recorder):
    """The bag finished (its subscriptions left for the teardown): its summary, or None (a warning) if
    finishing it failed; the run's summary is written either way."""
    if recorder is None or recorder.writer is None:
        return None
    try:
        return recorder.finish()
    except Exception as exc:
        print(f"run_system: warning: finishing the bag failed: {exc}", file=sys.stderr)
        return None


def within(seconds: float, work) -> bool:
    """Run ``work()`` in a daemon thread; whether it returned within ``seconds`` (its exception, if it
    raised in time, is raised here). A call stuck in the middleware cannot be interrupted: the thread is
    left to the process's exit."""
    import threading

    failure: list[BaseException] = []

    def run():
        try:
            work()
        except BaseException as exc:       # handed to the caller
            failure.append(exc)

    thread = threading.Thread(target=run, name="teardown", daemon=True)
    thread.start()
    thread.join(seconds)
    if failure:
        raise failure[0]
    return not thread.is_alive()
