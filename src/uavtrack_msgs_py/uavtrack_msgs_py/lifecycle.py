"""Managed (lifecycle) nodes: every uavtrack node follows the ROS 2 managed-node state machine.

A ``ManagedNode`` comes up *unconfigured* with only its lifecycle services and ``autostart``. Its
subclass says what each transition does:

- ``configure_node`` (configure): read and validate the parameters, create the publishers (lifecycle
  publishers: quiet until activated), subscriptions and core objects. A bad parameter raises
  ScenarioError: the transition fails with that reason (logged as ``configure failed: REASON``) and
  the node stays unconfigured.
- ``activate_node`` (activate): start publishing and acting; ``deactivate_node``: pause.
- ``cleanup`` destroys what configure built (its publishers, subscriptions and timers); ``shutdown``
  (from any primary state) cleans up and finishes the node; ``on_error`` cleans up and returns it to
  unconfigured.

``autostart`` (read-only, default false) lets a node started alone bring itself up: ``run_nodes``
configures and activates it at once, and takes it through deactivate, cleanup and shutdown when it
is done. Without it the node waits for a lifecycle manager (``run_system``) or ``uavtrack lifecycle set``.
"""

from __future__ import annotations

import traceback

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle.publisher import LifecyclePublisher
from rclpy.task import Future

from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py.parameters import declare_checked

AUTOSTART = "autostart"
#: the parameters every managed node declares (besides the scenario's)
MANAGED_PARAMETERS = (AUTOSTART,)
#: the lifecycle's primary states, by label
UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"


class ManagedNode(LifecycleNode):
    """A lifecycle node whose transitions call ``configure_node``, ``activate_node`` and
    ``deactivate_node``; ``done`` completes when its run is over, ``finalized`` at shutdown."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.autostart = bool(declare_checked(self, AUTOSTART, False, ParameterDescriptor(
            name=AUTOSTART, type=ParameterType.PARAMETER_BOOL, read_only=True,
            description="configure and activate at once, without a lifecycle manager (a node started alone)")))
        self.done = Future()
        self.finalized = Future()
        self.failure: str | None = None     # why the last transition failed
        self.configured = False
        self.active = False
        self.built_subscriptions: list = []
        # a line once the node exists (a staged start waits for each process's first log line)
        self.get_logger().info("unconfigured: " + ("bringing itself up (autostart)" if self.autostart else
                                                   "waiting for a lifecycle manager or 'uavtrack lifecycle set'"))

    # ---------------------------------------------------------------- what subclasses implement
    def configure_node(self) -> None:
        """Read the parameters and build the node (ScenarioError: a bad parameter)."""

    def activate_node(self) -> None:
        """Start publishing and acting."""

    def deactivate_node(self) -> None:
        """Pause: publishers are quiet from here (the lifecycle disables them)."""

    # ---------------------------------------------------------------- the transitions
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.configure_node()
        except ScenarioError as exc:
            self.fail("configure", str(exc))
            self.destroy_built()
            return TransitionCallbackReturn.FAILURE
        except Exception as exc:          # a bug, not a bad parameter: the traceback, then on_error
            self.fail("configure", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
            return TransitionCallbackReturn.ERROR
        self.failure = None
        self.configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        super().on_activate(state)          # the lifecycle publishers publish from here
        self.active = True
        self.activate_node()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate_node()
        super().on_deactivate(state)
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.destroy_built()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.destroy_built()
        self.finish_node()
        if not self.finalized.done():
            self.finalized.set_result(0)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.failure is None:
            self.fail(f"transition from {state.label}", "an error in a transition callback")
        self.active = False
        self.destroy_built()
        return TransitionCallbackReturn.SUCCESS

    # ---------------------------------------------------------------- helpers
    def fail(self, transition: str, reason: str) -> None:
        """Record and log why ``transition`` failed (a lifecycle manager reads the line from the log)."""
        self.failure = reason
        self.get_logger().error(f"{transition} failed: {reason}")

    def finish_node(self) -> None:
        """The node's run is over (``done``); called at shutdown if it had not finished."""
        if not self.done.done():
            self.done.set_result(0)

    def destroy_built(self) -> None:
        """Destroy what configure built: its lifecycle publishers, subscriptions and timers."""
        self.configured = False
        for timer in list(self.timers):
            self.destroy_timer(timer)
        for publisher in [p for p in self.publishers if isinstance(p, LifecyclePublisher)]:
            self._managed_entities.discard(publisher)
            self.destroy_publisher(publisher)
        for subscription in self.built_subscriptions:
            self.destroy_subscription(subscription)
        self.built_subscriptions = []

    @property
    def state_label(self) -> str:
        return self._state_machine.current_state[1]


def bring_up(node: ManagedNode) -> bool:
    """``autostart``: configure and activate ``node`` in-process; False (its ``failure`` says why) if it
    could not be configured."""
    if node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
        return False
    return node.trigger_activate() == TransitionCallbackReturn.SUCCESS


def bring_down(node: ManagedNode) -> None:
    """Take ``node`` from wherever it is through deactivate and cleanup to shutdown (finalized)."""
    if node.state_label == ACTIVE:
        node.trigger_deactivate()
    if node.state_label == INACTIVE:
        node.trigger_cleanup()
    if node.state_label != FINALIZED:
        node.trigger_shutdown()
