"""The ``uav`` node of UAV N (namespace ``/uavN``).

It flies the commanded heading of each step within its own turn limit (it clamps
whatever it is sent), then synthesises its noisy delay/Doppler measurement of
the target truth from its new position and publishes it with its odometry.

Lockstep: step k is flown once both the truth of step k and the command stamped
k have arrived. Realtime: step k is flown when its truth arrives, with the newest
command received; if that is not the command for step k it counts as late.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.task import Future

from uavtrack_core.agents import UavAgent
from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import conversions, qos, topics
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.runtime import run_node


class UavNode(Node):
    def __init__(self):
        super().__init__("uav")
        self.scenario = declare_scenario_parameters(self, extra_known=("uav_id",))
        sc = self.scenario
        from_ns = topics.uav_index_from_namespace(self.get_namespace())
        uav_id = declare_checked(self, "uav_id", (from_ns + 1) if from_ns is not None else 1, ParameterDescriptor(
            name="uav_id", description="which UAV of the scenario this node flies (1..N); defaults to K of /uavK",
            additional_constraints=f"integer in [1, {sc.n_uavs}]", read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=max(sc.n_uavs, 1), step=1)]))
        if not 1 <= uav_id <= sc.n_uavs:
            raise ScenarioError(f"parameter 'uav_id' is {uav_id}; allowed: integer in [1, {sc.n_uavs}]", "uav_id")
        self.index = uav_id - 1
        self.dt = sc.dt
        self.agent = UavAgent(sc, self.index, sc.seed)
        self.done = Future()
        self.truths: dict[int, object] = {}
        self.commands: dict[int, float] = {}
        self.latest_command: tuple[int, float] | None = None
        self.late_commands = 0
        self.ignored_commands = 0

        self.odom_pub = self.create_publisher(Odometry, topics.UAV_ODOM, qos.CONTROL)
        self.meas_pub = self.create_publisher(Vector3Stamped, topics.UAV_MEASUREMENT, qos.CONTROL)
        self.create_subscription(Odometry, topics.TARGET_TRUTH, self.on_truth, qos.CONTROL)
        self.create_subscription(QuaternionStamped, topics.UAV_CMD_HEADING, self.on_command, qos.CONTROL)
        self.publish_odometry()
        self.get_logger().info(
            f"UAV {uav_id} of {sc.n_uavs} at ({self.agent.position[0]:.1f}, {self.agent.position[1]:.1f}) m, "
            f"heading {math.degrees(self.agent.heading):.1f} deg, mode {sc.mode}")

    def publish_odometry(self) -> None:
        a = self.agent
        self.odom_pub.publish(conversions.uav_odometry_message(self.index, a.position, a.heading, a.speed,
                                                               a.step_index, self.dt))

    def on_truth(self, msg: Odometry) -> None:
        state, k = conversions.truth_from_message(msg, self.dt)
        if k <= self.agent.step_index:
            return
        self.truths[k] = state
        self.try_fly()

    def on_command(self, msg: QuaternionStamped) -> None:
        heading, k = conversions.command_from_message(msg, self.dt)
        if not math.isfinite(heading):
            self.ignored_commands += 1
            self.get_logger().warn(f"ignored a non-finite heading command for step {k}")
            return
        if k <= self.agent.step_index:
            return  # its step was flown without it (realtime) and counted late then
        self.commands[k] = heading
        if self.latest_command is None or k >= self.latest_command[0]:
            self.latest_command = (k, heading)
        self.try_fly()

    def try_fly(self) -> None:
        while True:
            k = self.agent.step_index + 1
            if k not in self.truths:
                return
            if k in self.commands:
                heading = self.commands[k]
            elif self.scenario.mode == "realtime":
                heading = self.latest_command[1] if self.latest_command else self.agent.heading
                self.late_commands += 1
            else:
                return
            self.fly_step(k, heading)

    def fly_step(self, k: int, heading: float) -> None:
        truth = self.truths.pop(k)
        self.commands = {s: h for s, h in self.commands.items() if s > k}
        self.truths = {s: t for s, t in self.truths.items() if s > k}
        self.agent.fly(heading)
        tau, doppler = self.agent.measure(truth)
        self.publish_odometry()
        self.meas_pub.publish(conversions.measurement_message(self.index, tau, doppler, k, self.dt))
        if k >= self.scenario.steps:
            self.finish()

    def finish(self) -> None:
        if not self.done.done():
            import rclpy.duration
            self.meas_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=1.0))
            self.odom_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=1.0))
            self.get_logger().info(f"UAV {self.index + 1} finished: {self.agent.step_index} steps, "
                                   f"{self.agent.clamped_commands} commands clamped, {self.late_commands} late")
            self.done.set_result(0)


def main(args=None) -> int:
    return run_node(UavNode, args)


if __name__ == "__main__":
    sys.exit(main())
