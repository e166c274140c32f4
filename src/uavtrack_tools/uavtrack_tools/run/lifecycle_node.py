"""The ``lifecycle_manager`` node: brings the graph's managed nodes to active the way ``run_system`` does
(``lifecycle.StartUp``: every node configured at once, then activated group by group, the world, the
UAVs, the base), for a graph that a launch file started. Nav2's ``lifecycle_manager`` is the model.

Parameters: ``node_names`` (the managed nodes, fully qualified), ``autostart`` (bring them up as soon as
their services are seen), ``startup_timeout`` (seconds; the bring-up fails past it, naming what it waited
for), ``shutdown_at_end`` (once the step-closing message of the scenario's last step is seen, shut every
node down as ``run_system`` does at the end of a run), and the scenario's parameters (the graph's params
file: its steps, dt and number of targets tell the end of the run). Services (``std_srvs/srv/Trigger``): ``~/startup``, ``~/shutdown`` (deactivate, cleanup and shut down
every node, the base first) and ``~/is_active``.
"""

from __future__ import annotations

import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import qos, topics
from uavtrack_msgs_py.parameters import declare_scenario_parameters
from uavtrack_msgs_py.stamps import stamp_step
from uavtrack_tools.ros.polling import POLL_PERIOD_S
from uavtrack_tools.run.failures import RunFailed
from uavtrack_tools.run.lifecycle import ExternalNode, LifecycleManager, StartUp, is_graph_node, shut_down

#: the manager's own parameters, beside the scenario's
OWN_PARAMETERS = ("node_names", "autostart", "startup_timeout", "shutdown_at_end")
#: run_system's --startup-timeout default
DEFAULT_STARTUP_TIMEOUT_S = 60.0


class LifecycleManagerNode(Node):
    """Nav2-style lifecycle manager over ``lifecycle.LifecycleManager`` (polled on a timer)."""

    def __init__(self):
        super().__init__("lifecycle_manager")
        names = self.declare_parameter("node_names", [""], ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
            description="the managed nodes to bring up, fully qualified (/sim, /uav1/uav, /base_station)")).value
        self.autostart = self.declare_parameter("autostart", True, ParameterDescriptor(
            description="configure and activate the nodes as soon as their lifecycle services are seen")).value
        self.timeout_s = self.declare_parameter("startup_timeout", DEFAULT_STARTUP_TIMEOUT_S, ParameterDescriptor(
            description="seconds the bring-up may take before it fails, naming what it waited for")).value
        self.shutdown_at_end = self.declare_parameter("shutdown_at_end", True, ParameterDescriptor(
            description="shut every node down once the step-closing message of the run's last step is seen")).value
        self.scenario = declare_scenario_parameters(self, extra_known=OWN_PARAMETERS)
        names = [name for name in names if name]
        if not names:
            raise ValueError("parameter 'node_names' is empty: name the managed nodes to bring up")
        strangers = [name for name in names if not is_graph_node(name)]
        if strangers:
            raise ValueError(f"parameter 'node_names': {', '.join(strangers)} is not a managed node of the uavtrack "
                             "graph (/sim, /uavK/uav, /base_station), whose activation order this manager keeps")
        if not self.timeout_s > 0:
            raise ValueError(f"parameter 'startup_timeout' must be positive, got {self.timeout_s}")
        self.manager = LifecycleManager(self, [ExternalNode(name) for name in names])
        self.startup: StartUp | None = None
        self.started_at = 0.0
        self.active = False
        # the services wait on the transitions' answers, which the executor's other thread takes
        services = ReentrantCallbackGroup()
        self.create_service(Trigger, "~/startup", self.on_startup, callback_group=services)
        self.create_service(Trigger, "~/shutdown", self.on_shutdown, callback_group=services)
        self.create_service(Trigger, "~/is_active", self.on_is_active, callback_group=services)
        self.create_timer(POLL_PERIOD_S, self.poll)
        if self.shutdown_at_end:
            topic = topics.step_topic(self.scenario.multi_target)
            kind = PointCloud2 if self.scenario.multi_target else Odometry
            self.create_subscription(kind, topic, self.on_step_closed, qos.of_topic(topic), callback_group=services)
        self.get_logger().info(f"managing {', '.join(names)}" + (" (autostart)" if self.autostart else ""))
        if self.autostart:
            self.begin()

    def begin(self) -> None:
        self.startup, self.started_at = StartUp(self.manager), time.monotonic()

    def poll(self) -> None:
        """Advance the bring-up; log once when every node is active, or why it failed."""
        if self.startup is None or self.active:
            return
        try:
            self.startup.advance(lambda: True, lambda: None, lambda _name: None)
            if not self.startup.running and time.monotonic() - self.started_at > self.timeout_s:
                raise RunFailed(f"not up within {self.timeout_s:g} s ({self.startup.waiting_for()})")
        except RunFailed as exc:
            self.get_logger().error(f"bring-up failed: {exc}")
            self.startup = None
            return
        if self.startup.running:
            self.active = True
            self.get_logger().info(f"every node active in {time.monotonic() - self.started_at:.2f} s")

    def on_step_closed(self, message) -> None:
        """The run's last step closed: every node shut down, the base first (as at the end of a run)."""
        if self.active and stamp_step(message.header.stamp, self.scenario.dt) >= self.scenario.steps:
            self.get_logger().info(f"step {self.scenario.steps} closed: the run is over, shutting the nodes down")
            self.on_shutdown(None, Trigger.Response())

    def on_startup(self, _request, response):
        if self.active:
            response.success, response.message = True, "already active"
        else:
            self.begin()
            response.success, response.message = True, "bringing the nodes up"
        return response

    def on_shutdown(self, _request, response):
        """Deactivate, clean up and shut down every node (answered once every round is answered or timed out)."""
        self.active, self.startup = False, None
        messages = []
        shut_down(self.manager, lambda: time.sleep(POLL_PERIOD_S),
                  self.timeout_s / 4, messages.append)
        response.success = not messages
        response.message = "; ".join(messages) or "every node shut down"
        self.get_logger().info(response.message)
        return response

    def on_is_active(self, _request, response):
        response.success = self.active
        response.message = "active" if self.active else "not active"
        return response


def main(args=None) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    try:
        node = LifecycleManagerNode()
    except (ValueError, ScenarioError) as exc:
        print(f"lifecycle_manager: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
