"""How every uavtrack node process starts and stops.

Its managed nodes (``lifecycle.ManagedNode``) come up unconfigured and wait for a lifecycle manager,
or bring themselves up with ``autostart``. Once every node is done the process waits for its readers'
acknowledgements, then for the manager to shut its nodes down (an autostarted node shuts itself
down), and exits.

Exit codes: 0 finished or stopped by SIGINT/SIGTERM; 2 invalid parameters (an autostarted node
that failed to configure: nothing was started); 1 any other failure. rclpy's own signal handlers turn
SIGINT and SIGTERM into a clean shutdown, so no Fast DDS segment is left behind.
"""

from __future__ import annotations

import faulthandler
import importlib
import inspect
import os
import signal
import sys
import time
from typing import Callable, Iterator

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
from rclpy.type_support import check_for_type_support

from uavtrack_core.scenario import ScenarioError

from . import hostcheck, qos, topics
from .lifecycle import ManagedNode, bring_down, bring_up
from .parent import die_with_parent

#: seconds the nodes of a process that have finished wait, together, for their readers' acknowledgements
FINISHED_ACK_TIMEOUT_S = 2.0
#: seconds a finished process waits for its lifecycle manager to shut its managed nodes down
FINALIZE_TIMEOUT_S = 10.0
#: seconds a node may take to destroy itself and shut rclpy down before its threads' stacks are dumped
EXIT_HANG_REPORT_S = 2.0


def wait_for_acknowledgements(node, publishers, timeout_s: float) -> list[str]:
    """Block until every reliable ``publishers``' samples are acknowledged by all matched readers, or
    ``timeout_s`` in all has passed; the topics still unacknowledged (logged). A node calls it before it
    exits: a writer destroyed with samples in flight loses them (the last step's markers were lost so)."""
    deadline = time.monotonic() + timeout_s
    pending = []
    for publisher in publishers:
        remaining = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9))):
            pending.append(publisher.topic_name)
    if pending:
        node.get_logger().warn(f"exiting with samples not acknowledged within {timeout_s:g} s on {pending}")
    return pending


#: ``UAVTRACK_EXECUTOR``: ``events`` (default) rclpy's EventsExecutor, ``single`` SingleThreadedExecutor
EXECUTORS = ("single", "events")
DEFAULT_EXECUTOR = "events"


def make_executor(required: str | None = None):
    """The nodes' executor: ``required`` if the node needs one kind, else ``UAVTRACK_EXECUTOR`` or
    ``DEFAULT_EXECUTOR``.

    rclpy 7.1's (experimental) EventsExecutor dispatches from the middleware's events instead of
    rebuilding a wait set on every wake-up: py-spy put about half of every node process's CPU in
    SingleThreadedExecutor's wait-set rebuild and task wrapping. It cannot call a callback that
    takes the message info ("SystemError: null argument to internal routine"), so no node's callback
    does (raw ones work in rclpy 7.1.6: the base's); and its spin needs a finite timeout (the
    infinite-deadline wait never returns).

    It can be the default because nothing depends on the orchestrator keeping up with the faster
    loop (on a loaded machine its polling falls seconds behind): a process to be killed at a step
    kills itself there (``kill_if_past``), and the orchestrator drains every queue before it handles
    a death. ``single`` (``UAVTRACK_EXECUTOR=single``) is rclpy's stable executor."""
    kind = required or os.environ.get("UAVTRACK_EXECUTOR", DEFAULT_EXECUTOR)
    if kind not in EXECUTORS:
        raise ScenarioError(f"UAVTRACK_EXECUTOR must be one of {', '.join(EXECUTORS)}, got {kind!r}", "UAVTRACK_EXECUTOR")
    if kind == "events":
        return EventsExecutor()
    return SingleThreadedExecutor()


#: ``UAVTRACK_START_AFTER``: a file a node process waits for before it creates its DDS participant
#: (``rclpy.init``), so that a launcher can order the participants of processes it started together
#: (run_system --secure, see ``uavtrack_tools.secure.plan.start_stages``); unset: no wait
START_AFTER_VARIABLE = "UAVTRACK_START_AFTER"
START_AFTER_TIMEOUT_S = 300.0
#: ``UAVTRACK_START_AFTER_TIMEOUT``: seconds to wait at the gate instead of ``START_AFTER_TIMEOUT_S``;
#: ``inf`` for a warm spare (``uavtrack_tools.run.processes``), which may wait for the whole run and ends
#: with its launcher (``parent``)
START_AFTER_TIMEOUT_VARIABLE = "UAVTRACK_START_AFTER_TIMEOUT"


def wait_for_start_gate(environ=os.environ, timeout_s: float | None = None) -> None:
    """Return once the file named by ``UAVTRACK_START_AFTER`` exists (at once when unset); exit with
    code 1 after ``timeout_s`` (default ``UAVTRACK_START_AFTER_TIMEOUT`` or ``START_AFTER_TIMEOUT_S``:
    its launcher is gone), before anything of ROS was created."""
    gate = environ.get(START_AFTER_VARIABLE)
    if not gate:
        return
    if timeout_s is None:
        text = environ.get(START_AFTER_TIMEOUT_VARIABLE, "").strip()
        try:
            timeout_s = float(text) if text else START_AFTER_TIMEOUT_S
        except ValueError:
            print(f"error: {START_AFTER_TIMEOUT_VARIABLE} must be a number of seconds or inf, got {text!r}",
                  file=sys.stderr)
            raise SystemExit(2) from None
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(gate):
        if time.monotonic() > deadline:
            print(f"error: {START_AFTER_VARIABLE}={gate} did not appear within {timeout_s:g} s", file=sys.stderr)
            raise SystemExit(1)
        time.sleep(0.02)


#: what every node process creates endpoints of: the graph's messages, rcl's own topics, the parameter
#: and lifecycle services (``package/kind/Name``)
PRELOADED_TYPES = (*sorted(set(topics.TYPES.values())), *(type_name for type_name, _ in qos.ROS_TOPICS.values()),
                   "rcl_interfaces/srv/DescribeParameters", "rcl_interfaces/srv/GetParameterTypes",
                   "rcl_interfaces/srv/GetParameters", "rcl_interfaces/srv/ListParameters",
                   "rcl_interfaces/srv/SetParameters", "rcl_interfaces/srv/SetParametersAtomically",
                   "lifecycle_msgs/msg/TransitionEvent", "lifecycle_msgs/srv/ChangeState", "lifecycle_msgs/srv/GetState",
                   "lifecycle_msgs/srv/GetAvailableStates", "lifecycle_msgs/srv/GetAvailableTransitions")


def preload_type_supports(names=PRELOADED_TYPES) -> None:
    """Load the C type supports of ``names`` now. rclpy loads each with the first endpoint of its type,
    after the start gate, where it delayed a node's participant by about 0.3 s (timed: 114 ms for
    DiagnosticArray, 160 ms for QuaternionStamped's geometry_msgs, 32 ms for MarkerArray); before the
    gate it overlaps with the launcher's own start-up."""
    for name in names:
        package, kind, type_name = name.split("/")
        check_for_type_support(getattr(importlib.import_module(f"{package}.{kind}"), type_name))


#: ``UAVTRACK_KILL_AFTER_STEP``: fault injection (``run_system --kill NODE@STEP``). A process started with
#: it SIGKILLs itself when one of its nodes is about to begin the step after STEP (``kill_if_past``),
#: so the fault lands at that step however far behind the orchestrator's view of the run is
KILL_AFTER_STEP_VARIABLE = "UAVTRACK_KILL_AFTER_STEP"


def kill_after_step(environ=os.environ) -> int | None:
    """The step ``UAVTRACK_KILL_AFTER_STEP`` names (None when unset); ScenarioError if it is not a step."""
    value = environ.get(KILL_AFTER_STEP_VARIABLE, "").strip()
    if not value:
        return None
    if not value.isdigit():
        raise ScenarioError(f"{KILL_AFTER_STEP_VARIABLE} must be a step number (an integer >= 0), got {value!r}",
                            KILL_AFTER_STEP_VARIABLE)
    return int(value)


_KILL_AFTER_STEP: int | None = None   # read by run_nodes


def kill_if_past(node, step: int) -> None:
    """SIGKILL this process, as ``kill -9`` would, if ``step`` (the step ``node`` is about to begin) is past
    ``UAVTRACK_KILL_AFTER_STEP``: everything of the steps up to it has been published and received."""
    if _KILL_AFTER_STEP is not None and step > _KILL_AFTER_STEP:
        node.get_logger().warn(f"fault injection: SIGKILL after step {_KILL_AFTER_STEP} "
                               f"({KILL_AFTER_STEP_VARIABLE})")
        os.kill(os.getpid(), signal.SIGKILL)


def _all_of(futures: list[Future]) -> Future:
    """A Future done once every one of ``futures`` is, with the largest of their results."""
    all_done = Future()

    def check(_future=None) -> None:
        if not all_done.done() and all(f.done() for f in futures):
            all_done.set_result(max((int(f.result() or 0) for f in futures), default=0))

    for future in futures:
        future.add_done_callback(check)
    check()
    return all_done


def finalize(executor, managed: list[ManagedNode], timeout_s: float = FINALIZE_TIMEOUT_S) -> None:
    """Shut the finished managed nodes down: an autostarted one itself (deactivate, cleanup, shutdown);
    the others are the manager's, waited for (spinning) at most ``timeout_s``."""
    for node in managed:
        if node.autostart:
            bring_down(node)
    waiting = _all_of([node.finalized for node in managed if not node.autostart]) if managed else None
    deadline = time.monotonic() + timeout_s
    while waiting is not None and not waiting.done() and rclpy.ok() and time.monotonic() < deadline:
        executor.spin_until_future_complete(waiting, timeout_sec=min(1.0, max(0.01, deadline - time.monotonic())))
    if waiting is not None and not waiting.done():
        left = [n.get_fully_qualified_name() for n in managed if not n.finalized.done()]
        managed[0].get_logger().warn(f"no lifecycle shutdown within {timeout_s:g} s for {left}: exiting")


def run_node(make_node: Callable[[], "rclpy.node.Node"], args=None, executor_kind: str | None = None,
             preload: Callable[[], None] | None = None) -> int:
    """Init rclpy, build the node, spin until it reports done (``node.done`` Future) or a signal."""
    return run_nodes(lambda: iter([make_node()]), args, executor_kind, preload)


def run_nodes(make_nodes: Callable[[], Iterator], args=None, executor_kind: str | None = None,
              preload: Callable[[], None] | None = None) -> int:
    """Init rclpy, build the nodes ``make_nodes()`` yields (one context, one executor: the composition
    pattern), spin until every node with a ``done`` Future has completed it, or a signal.
    Nodes built before one that fails to build are destroyed too. ``preload``: what the nodes import
    lazily, imported before a start gate (a process that waits at one: a warm spare, a staged start)."""
    try:
        die_with_parent()              # a launcher's child ends with it (``parent``)
        preload_type_supports()
        if preload is not None and os.environ.get(START_AFTER_VARIABLE):
            preload()
        # rclpy's first log call finds its caller with inspect, which first maps every loaded module to its
        # file (realpath of each): 0.1 s of a node's construction after the gate, here before it
        inspect.getframeinfo(sys._getframe())
        wait_for_start_gate()
    except KeyboardInterrupt:            # stopped before it began: nothing to clean up
        return 0
    if refusal := hostcheck.certificate_refusal():     # another host's TLS certificate
        print(f"error: {refusal}", file=sys.stderr)
        return 2
    rclpy.init(args=args if args is not None else sys.argv)
    nodes: list = []
    executor = None
    code = 0
    try:
        global _KILL_AFTER_STEP
        _KILL_AFTER_STEP = kill_after_step()
        for node in make_nodes():
            nodes.append(node)
        executor = make_executor(executor_kind)
        for node in nodes:
            executor.add_node(node)
        managed = [node for node in nodes if isinstance(node, ManagedNode)]
        for node in managed:
            if node.autostart and not bring_up(node):
                raise ScenarioError(f"{node.get_fully_qualified_name()}: {node.failure}", "autostart")
        futures = [node.done for node in nodes if getattr(node, "done", None) is not None]
        if futures:
            all_done = _all_of(futures)
            while not all_done.done() and rclpy.ok():
                # a finite timeout: the EventsExecutor's wait on an infinite deadline never returns
                executor.spin_until_future_complete(all_done, timeout_sec=1.0)
            code = int(all_done.result() or 0) if all_done.done() else 0
            if all_done.done():   # before the writers go: what the nodes published must reach its readers
                deadline = time.monotonic() + FINISHED_ACK_TIMEOUT_S
                for node in nodes:
                    wait_for_acknowledgements(node, node.publishers, max(0.0, deadline - time.monotonic()))
                finalize(executor, managed)
        else:
            forever = Future()
            while rclpy.ok():
                executor.spin_until_future_complete(forever, timeout_sec=1.0)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        # a node that hangs while closing says where (in its log) instead of waiting silently for SIGKILL
        faulthandler.dump_traceback_later(EXIT_HANG_REPORT_S, exit=False)
        if executor is not None:
            # the executor must let go of the nodes' handles first, or destroy_node waits for ever in
            # destroy_when_not_in_use (seen with both executors: a bare-loop sim hung there at exit);
            # shutdown also drops SingleThreadedExecutor's suspended wait generator, which holds them
            for node in nodes:
                executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
        for node in reversed(nodes):
            closing = getattr(node, "close", None)
            if closing is not None:
                closing()
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return code
