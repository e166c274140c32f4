"""The ``base_station`` node: EKF plus the centralized heading controller.

Start: once every UAV has reported its initial odometry and the estimate has its
expected subscribers, it publishes the initial estimate (step 0) and the
commands of step 1. Step k closes when every UAV's measurement and odometry of
step k are in (lockstep), or at ``system.deadline_fraction`` of the step in
realtime with whatever arrived (missing ones counted; later arrivals counted
late). Closing a step: EKF update with the UAVs that reported, publish the
estimate, diagnostics and markers, then predict and command step k+1.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from visualization_msgs.msg import MarkerArray

from uavtrack_base.fleet import FleetView
from uavtrack_core.agents import Tracker
from uavtrack_msgs_py import conversions, diagnostics, markers, qos, topics
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.runtime import run_node
from uavtrack_msgs_py.stamps import stamp_step

NODE_PARAMETERS = ("min_estimate_subscribers",)


class BaseStationNode(Node):
    def __init__(self):
        super().__init__("base_station")
        self.scenario = sc = declare_scenario_parameters(self, extra_known=NODE_PARAMETERS)
        self.min_estimate_subscribers = declare_checked(
            self, "min_estimate_subscribers", 1, ParameterDescriptor(
                name="min_estimate_subscribers", read_only=True,
                description="subscribers /target/estimate must have before step 0 is published (the sim, "
                            "plus any monitor or recorder that must see every step)",
                additional_constraints="integer in [0, 100]",
                integer_range=[IntegerRange(from_value=0, to_value=100, step=1)]))
        self.dt, self.n = sc.dt, sc.n_uavs
        self.tracker = Tracker(sc, sc.controller, sc.seed)
        self.fleet = FleetView(self.n, sc.uav_speed, sc.dt, sc.turn_limit)
        self.done = Future()
        self.step = 0               # the step being collected (0: not started)
        self.measurements: list[dict[int, tuple[float, float, int]]] = [{} for _ in range(self.n)]
        self.deadline_timer = None
        self.counts = {"missing": 0, "late": 0}
        self.clock_step = 0

        self.estimate_pub = self.create_publisher(Odometry, topics.TARGET_ESTIMATE, qos.CONTROL)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.viz_pub = self.create_publisher(MarkerArray, topics.VISUALIZATION, qos.VISUALIZATION)
        self.cmd_pubs = [self.create_publisher(QuaternionStamped, topics.uav_topic(i, topics.UAV_CMD_HEADING),
                                               qos.CONTROL) for i in range(self.n)]
        for i in range(self.n):
            self.create_subscription(Odometry, topics.uav_topic(i, topics.UAV_ODOM),
                                     lambda msg, i=i: self.on_odometry(i, msg), qos.CONTROL)
            self.create_subscription(Vector3Stamped, topics.uav_topic(i, topics.UAV_MEASUREMENT),
                                     lambda msg, info, i=i: self.on_measurement(i, msg, info), qos.CONTROL)
        if sc.mode == "realtime":
            self.create_subscription(ClockMsg, topics.CLOCK, self.on_clock, qos.CLOCK)
        self.start_timer = self.create_timer(0.02, self.try_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"base station: {self.n} UAVs, controller {sc.controller}, mode {sc.mode}, "
                               f"waiting for every UAV's initial odometry")

    # ---------------------------------------------------------------- inputs
    def on_odometry(self, i: int, msg: Odometry) -> None:
        position, heading, k = conversions.uav_state_from_message(msg, self.dt)
        self.fleet.report(i, k, position, heading)
        if self.step == 0:
            self.try_start()
        elif k == self.step:
            self.try_close()

    def on_measurement(self, i: int, msg: Vector3Stamped, info) -> None:
        tau, doppler, k, _frame = conversions.measurement_from_message(msg, self.dt)
        if k < self.step:
            self.counts["late"] += 1
            return
        source_ns = int(info.get("source_timestamp", 0)) if isinstance(info, dict) else 0
        self.measurements[i][k] = (tau, doppler, source_ns)
        if k == self.step:
            self.try_close()

    def on_clock(self, msg: ClockMsg) -> None:
        self.clock_step = max(self.clock_step, stamp_step(msg.clock, self.dt))
        self.arm_deadline()

    def arm_deadline(self) -> None:
        """Realtime: once the sim's clock has reached the step being collected, close it at the deadline."""
        if self.step > 0 and self.clock_step >= self.step and self.deadline_timer is None:
            delay = self.scenario.deadline_fraction * self.dt / self.scenario.rate
            self.deadline_timer = self.create_timer(delay, self.on_deadline,
                                                    clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_deadline(self) -> None:
        self.cancel_deadline()
        if self.step > 0 and not self.done.done():
            self.close_step(self.step)

    def cancel_deadline(self) -> None:
        if self.deadline_timer is not None:
            self.deadline_timer.cancel()
            self.destroy_timer(self.deadline_timer)
            self.deadline_timer = None

    # ---------------------------------------------------------------- steps
    def try_start(self) -> None:
        if self.step != 0 or not self.fleet.all_reported(0):
            return
        if self.estimate_pub.get_subscription_count() < self.min_estimate_subscribers:
            return
        self.start_timer.cancel()
        self.get_logger().info("graph complete: publishing the initial estimate and the first commands")
        self.publish_step_outputs(0, None, [])
        self.command_next(0)

    def try_close(self) -> None:
        k = self.step
        if all(k in self.measurements[i] and self.fleet.reported(i, k) for i in range(self.n)):
            self.close_step(k)

    def close_step(self, k: int) -> None:
        self.cancel_deadline()
        used = [i for i in range(self.n) if k in self.measurements[i] and self.fleet.reported(i, k)]
        missing = self.n - len(used)
        self.counts["missing"] += missing
        z = np.full(2 * self.n, np.nan)
        positions = np.zeros((self.n, 2))
        headings = np.zeros(self.n)
        newest_source_ns = 0
        for i in used:
            tau, doppler, source_ns = self.measurements[i].pop(k)
            z[i], z[self.n + i] = tau, doppler
            positions[i], headings[i] = self.fleet.state_at(i, k)
            newest_source_ns = max(newest_source_ns, source_ns)
        for i in range(self.n):
            self.measurements[i] = {s: m for s, m in self.measurements[i].items() if s > k}
        result = self.tracker.update(z, positions, headings, np.array(used, dtype=int))
        self.publish_step_outputs(k, result, used, newest_source_ns)
        if k >= self.scenario.steps:
            self.finish()
        else:
            self.command_next(k)

    def command_next(self, k: int) -> None:
        """Predict to step k+1, choose its headings and send them."""
        positions, headings = self.fleet.states_at(k)
        decision = self.tracker.plan(positions, headings)
        self.fleet.sent(k + 1, decision.headings)
        for i, pub in enumerate(self.cmd_pubs):
            pub.publish(conversions.command_message(float(decision.headings[i]), k + 1, self.dt))
        self.step = k + 1
        if self.scenario.mode == "realtime":
            self.arm_deadline()

    def publish_step_outputs(self, k: int, result, used, newest_source_ns: int = 0) -> None:
        tr = self.tracker
        self.estimate_pub.publish(conversions.estimate_message(tr.state, tr.covariance, k, self.dt))
        now_ns = time.time_ns()
        values = {
            "step": k,
            "nis": result.nis if result is not None else 0.0,
            "nis_dof": 2 * len(used),
            "trace_p": float(np.trace(tr.covariance)),
            "used_uavs": ",".join(str(i + 1) for i in used),
            "missing_this_step": (self.n - len(used)) if result is not None else 0,
            "missing_total": self.counts["missing"],
            "late_total": self.counts["late"],
            "measurement_to_estimate_ms": (now_ns - newest_source_ns) / 1e6 if newest_source_ns else 0.0,
            "plan_ms": tr.plan_seconds * 1e3,
            "state_covariance": diagnostics.covariance_text(tr.covariance),
        }
        level = diagnostics.OK if (result is None or len(used) == self.n) else diagnostics.WARN
        statuses = [diagnostics.status(diagnostics.FILTER_STATUS, level,
                                       f"step {k}: {len(used)}/{self.n} UAVs" if result is not None else "initial",
                                       values)]
        for i in range(self.n):
            stale = self.fleet.staleness(i, k)
            statuses.append(diagnostics.status(
                diagnostics.link_status_name(i),
                diagnostics.STALE if stale >= diagnostics.STALE_STEPS else diagnostics.OK,
                "stale" if stale >= diagnostics.STALE_STEPS else "ok",
                {"last_step": self.fleet.last_step[i], "staleness_steps": stale}))
        self.diag_pub.publish(diagnostics.diagnostics_message(k, self.dt, statuses))
        positions, headings = self.fleet.states_at(k)
        self.viz_pub.publish(markers.base_markers(tr.state, tr.covariance, positions, headings, k, self.dt))

    def finish(self) -> None:
        if not self.done.done():
            self.estimate_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
            self.get_logger().info(f"base station finished: {self.step} steps, "
                                   f"{self.counts['missing']} missing, {self.counts['late']} late")
            self.done.set_result(0)


def main(args=None) -> int:
    return run_node(BaseStationNode, args)


if __name__ == "__main__":
    sys.exit(main())
