"""The ``uav`` node of UAV N (namespace ``/uavN``).

It flies the commanded heading of each step within its own turn limit (it clamps
whatever it is sent), then synthesises its noisy delay/Doppler measurement of
the target truth from its new position and publishes it with its odometry.

Lockstep: step k is flown once both the truth of step k and the command stamped
k have arrived. Realtime: step k is flown when its truth arrives, with the newest
command received; if that is not the command for step k it counts as late.

Faults: a non-finite command is ignored (the UAV holds its heading for
that step); an out-of-limit one is clamped; one for a step already flown is refused,
and a second one for the same step replaces the first (both counted, as
``refused_commands`` and ``duplicate_commands``: the base sends one command per step,
so a duplicate means a second publisher on the topic); after ``uav.failsafe_steps`` steps
without a command the UAV orbits (``failsafe``). Faults are injected from stream
FAULTS (``faults``). Respawn: parameters ``resume_step`` R > 0 and
``resume_x/resume_y/resume_heading`` (its last published odometry) start the node
at step R with its noise and fault streams advanced past steps 1..R, so it
continues exactly where it left off; it then catches up from the transient-local
history of truth and commands. That history holds the last ``qos.CONTROL_DEPTH``
steps: a node that comes back further behind than that finds the oldest truth it
receives beyond its next step. Samples of one writer arrive in order, so the
steps in between will never come: it flies them without measuring (the heading
as when commands are late, ``uav.failsafe_steps`` included) and counts them
(``unmeasured_steps``). A missing command with a later one received is lost the
same way and the step is flown as with a late command. The counters are logged at exit and published,
when they change, as status ``uavN: flight`` on /diagnostics.

Many targets (``Scenario.multi_target``): the truth is every present target's (``/targets/truth``) and
the UAV publishes its ``EchoSensor``'s echoes of the step (``/uavN/echoes``, an empty cloud when it
detected nothing) in place of its measurement, with the measurement faults applied to the list as a
whole (``FaultInjector.apply_echoes``). A respawned UAV replays its echo streams over steps 1..R.

A managed node (``uavtrack_msgs_py.lifecycle``): configure reads the scenario and creates its
endpoints; activate publishes its odometry (the initial state, or where it resumes); while inactive
it publishes nothing and obeys no command: it flies each step as its truth arrives, on its
command-loss failsafe.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from uavtrack_core.agents import UavAgent
from uavtrack_core.multitarget.echoes import EchoSensor
from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import clouds, conversions, diagnostics, endpoints, qos, topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.lifecycle import MANAGED_PARAMETERS, ManagedNode
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.runtime import kill_if_past, run_node
from uavtrack_uav.failsafe import HOLD, step_heading
from uavtrack_uav.faults import FaultInjector
from uavtrack_uav.resume import RESUME_PARAMETERS, declare_resume


def read_truth(node: Node, data: bytes, dt: float):
    """``(state, step)`` of a serialized /target/truth, or None for bytes that are not one (any raw
    publisher can send them): dropped, with a warning on ``node`` at most every 5 s."""
    try:
        return conversions.truth_from_cdr(data, dt)
    except CdrError as exc:
        node.get_logger().warn(f"dropped a malformed /target/truth message ({exc})", throttle_duration_sec=5.0)
        return None


def read_targets(node: Node, data: bytes, dt: float):
    """``((ids, states), step)`` of a serialized /targets/truth, or None (dropped as ``read_truth``'s)."""
    try:
        ids, states, k = clouds.targets_truth_from_cdr(data, dt)
    except CdrError as exc:
        node.get_logger().warn(f"dropped a malformed /targets/truth message ({exc})", throttle_duration_sec=5.0)
        return None
    return (ids, states), k


class UavNode(ManagedNode):
    def __init__(self, namespace: str | None = None, subscribe_truth: bool = True):
        """``namespace`` ``/uavK`` when hosted in a fleet process; standalone, ``-r __ns:=/uavK`` sets it.
        ``subscribe_truth`` False: the host calls ``take_truth`` (a fleet's one /target/truth subscription)."""
        super().__init__("uav", namespace=namespace)
        self.subscribe_truth = subscribe_truth

    def configure_node(self) -> None:
        # uav_ids: the fleet container's parameter, seen by every node of its process when given with -p
        self.scenario = declare_scenario_parameters(
            self, extra_known=("uav_id", "uav_ids") + RESUME_PARAMETERS + MANAGED_PARAMETERS)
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
        self.faults = FaultInjector(sc.faults, self.agent.noise_std, sc.seed, self.index)
        self.multi = sc.multi_target
        self.sensor = EchoSensor(sc, self.index, sc.seed) if self.multi else None
        resume = declare_resume(self, sc.steps)
        self.resumed_after = 0            # steps flown by a previous process of this UAV (their commands are history)
        if resume is not None:
            self.resumed_after = resume[0]
            step, x, y, heading = resume
            a = self.agent
            a.place(x, y, heading, step)
            a.skip_measurements(step)             # the noise draws of steps 1..R
            self.faults.skip(step)
            for s in range(1, step + 1):
                self.skip_echoes(s)
        self.truths: dict[int, object] = {}
        self.commands: dict[int, float | None] = {}
        self.latest_command: tuple[int, float] | None = None
        self.late_commands = 0
        self.ignored_commands = 0
        self.malformed_commands = 0       # bytes on cmd_heading that are not a QuaternionStamped
        self.refused_commands = 0         # for a step already flown (not replayed history, not late)
        self.flown_without_command: set[int] = set()   # realtime: steps whose command may still come, late
        self.duplicate_commands = 0       # a second command for a step that already had one
        self.missed_commands = 0          # consecutive steps flown without a command
        self.failsafe_steps_flown = 0
        self.failsafe_engagements = 0
        self.finish_timer = None          # the last step flown: finish once the current callback is done
        self.unmeasured_steps = 0         # flown without their truth (lost from the history)
        self.last_unmeasured: int | None = None
        self.reported_counts: dict | None = None

        self.diag_pub = endpoints.publisher(self, DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.odom_pub = endpoints.publisher(self, Odometry, topics.UAV_ODOM, qos.CONTROL)
        self.meas_pub = endpoints.publisher(self, PointCloud2 if self.multi else Vector3Stamped,
                                            topics.measurement_topic(self.multi), qos.CONTROL)
        # raw: the fields are read from the serialized messages (conversions.*_from_cdr), no message objects
        if self.subscribe_truth:
            endpoints.subscription(self, PointCloud2 if self.multi else Odometry, topics.truth_topic(self.multi),
                                   self.on_truth, qos.CONTROL, raw=True)
        endpoints.subscription(self, QuaternionStamped, topics.UAV_CMD_HEADING, self.on_command, qos.CONTROL,
                               raw=True)
        self.reported_counts = self.counts(False)   # a flight status goes out only when a counter changes
        self.get_logger().info(
            f"UAV {uav_id} of {sc.n_uavs} at ({self.agent.position[0]:.1f}, {self.agent.position[1]:.1f}) m, "
            f"heading {math.degrees(self.agent.heading):.1f} deg, mode {sc.mode}"
            + (f", resuming after step {self.agent.step_index}" if resume is not None else "")
            + (f", injecting faults {sc.faults}" if self.faults.active else ""))

    def activate_node(self) -> None:
        self.publish_odometry()

    def deactivate_node(self) -> None:
        if not self.done.done():
            self.get_logger().warn(f"UAV {self.index + 1} inactive after step {self.agent.step_index}: "
                                   f"publishing nothing, obeying no command (command-loss failsafe)")

    def publish_odometry(self) -> None:
        a = self.agent
        self.odom_pub.publish(conversions.uav_odometry_cdr(self.index, a.position, a.heading, a.speed,
                                                               a.step_index, self.dt))

    def skip_echoes(self, k: int) -> None:
        """Many targets: draw step k's echoes and drop them (a step flown without its truth, or before a
        respawn): the echo streams then stand where a UAV that measured would have left them."""
        if self.sensor is not None:
            ids = self.scenario.targets.alive(k)
            self.sensor.measure(np.array([1.0, 2.0]), np.zeros(2), ids, np.tile([3.0, 4.0, 0.0, 0.0], (len(ids), 1)))

    def on_truth(self, data: bytes) -> None:
        """A serialized /target/truth (``read_truth``) or /targets/truth (``read_targets``)."""
        truth = (read_targets if self.multi else read_truth)(self, data, self.dt)
        if truth is not None:
            self.take_truth(*truth)

    def take_truth(self, state, k: int) -> None:
        if not self.configured or k <= self.agent.step_index:
            return
        self.truths[k] = state
        self.try_fly()

    def on_command(self, data: bytes) -> None:
        """A serialized heading command; bytes that are not a QuaternionStamped are dropped and counted
        (``malformed_commands``); an inactive UAV obeys none."""
        if not self.active:
            return
        try:
            heading, k = conversions.command_from_cdr(data, self.dt)
        except CdrError as exc:
            self.malformed_commands += 1
            if self.malformed_commands <= 10:
                self.get_logger().warn(f"dropped a malformed heading command ({exc}) [{self.malformed_commands} "
                                       f"so far]")
            return
        if k <= self.agent.step_index:
            # not for a step still to fly: refused, and counted unless it is the late command of a step
            # flown without one (realtime: counted late then) or the transient-local history of the steps
            # a previous process of this UAV flew
            if k in self.flown_without_command:
                self.flown_without_command.discard(k)
            elif k > self.resumed_after:
                self.refused_commands += 1
                if self.refused_commands <= 10:
                    self.get_logger().warn(f"refused a heading command for step {k}: step {self.agent.step_index} "
                                           f"is flown [{self.refused_commands} refused so far]")
            return
        if k in self.commands:
            self.duplicate_commands += 1
            if self.duplicate_commands <= 10:
                self.get_logger().warn(f"a second heading command for step {k}: a second publisher on "
                                       f"{self.get_namespace()}/cmd_heading? [{self.duplicate_commands} so far]")
        if not math.isfinite(heading):
            self.ignored_commands += 1
            self.get_logger().warn(f"ignored a non-finite heading command for step {k}: holding the heading "
                                   f"[{self.ignored_commands} ignored so far]")
            self.commands[k] = HOLD
        else:
            self.commands[k] = heading
            if self.latest_command is None or k >= self.latest_command[0]:
                self.latest_command = (k, heading)
        self.try_fly()

    def try_fly(self) -> None:
        while True:
            k = self.agent.step_index + 1
            truth_lost = k not in self.truths and any(s > k for s in self.truths)
            if k not in self.truths and not truth_lost:
                return
            has = k in self.commands
            command_lost = not has and any(s > k for s in self.commands)
            if not has and self.scenario.mode != "realtime" and self.active and not (truth_lost or command_lost):
                return
            if truth_lost:
                self.warn_truth_lost(k)
            latest = self.latest_command[1] if self.latest_command else None
            heading, self.missed_commands, mode = step_heading(
                self.agent.heading, self.commands.get(k), has, latest, self.missed_commands,
                self.scenario.failsafe_steps, self.agent.turn_limit)
            if not has:
                self.flown_without_command = {s for s in self.flown_without_command if s > k - 100} | {k}
            if mode == "late":
                self.late_commands += 1
            elif mode == "failsafe":
                self.failsafe_steps_flown += 1
                if self.missed_commands == self.scenario.failsafe_steps:
                    self.failsafe_engagements += 1
                    self.get_logger().warn(f"step {k}: no command for {self.missed_commands} steps: command-loss "
                                           f"failsafe engaged, orbiting at the turn limit")
            elif self.failsafe_steps_flown and self.missed_commands == 0 and mode in ("command", "hold") \
                    and self.reported_counts and self.reported_counts.get("failsafe_active"):
                self.get_logger().info(f"step {k}: commands are back; failsafe released")
            self.fly_step(k, heading, mode == "failsafe")

    def warn_truth_lost(self, k: int) -> None:
        """Once per gap: the truths of steps k .. (oldest received) - 1 are gone from the history."""
        if self.last_unmeasured == k - 1:
            return  # the same gap
        first = min(s for s in self.truths if s > k)
        self.get_logger().warn(f"steps {k}..{first - 1}: their truth is no longer in the history "
                               f"({first - k} steps behind the run); flying them without measuring")

    def fly_step(self, k: int, heading: float, failsafe: bool = False) -> None:
        kill_if_past(self, k)
        truth = self.truths.pop(k, None)
        self.commands = {s: h for s, h in self.commands.items() if s > k}
        self.truths = {s: t for s, t in self.truths.items() if s > k}
        clamped = self.agent.clamped_commands
        self.agent.fly(heading)
        if self.agent.clamped_commands > clamped and self.agent.clamped_commands <= 10:
            self.get_logger().warn(f"step {k}: command beyond the turn limit, clamped "
                                   f"[{self.agent.clamped_commands} so far]")
        if truth is None:
            self.agent.skip_measurements(1)
            self.faults.skip(1)
            self.skip_echoes(k)
            self.unmeasured_steps += 1
            self.last_unmeasured = k
            self.publish_odometry()
        elif self.multi:
            echoes = self.sensor.measure(self.agent.position, self.agent.velocity, *truth)
            values, fault = self.faults.apply_echoes(echoes.values)
            self.publish_odometry()
            if fault != "dropout":
                self.meas_pub.publish(clouds.echoes_cdr(self.index, values, k, self.dt))
        else:
            tau, doppler = self.agent.measure(truth)
            tau, doppler, fault = self.faults.apply(tau, doppler)
            self.publish_odometry()
            if fault != "dropout":
                self.meas_pub.publish(conversions.measurement_cdr(self.index, tau, doppler, k, self.dt))
        self.publish_counts(k, failsafe)
        if k >= self.scenario.steps and self.finish_timer is None:
            # after this callback: a fleet's shared truth callback flies every UAV's last step first (each
            # UAV's finishing, 32 log lines, pushed the last ones past a realtime step's deadline)
            self.finish_timer = self.create_timer(0.0, self.finish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def counts(self, failsafe: bool) -> dict:
        return {"clamped_commands": self.agent.clamped_commands, "ignored_commands": self.ignored_commands,
                "malformed_commands": self.malformed_commands,
                "refused_commands": self.refused_commands, "duplicate_commands": self.duplicate_commands,
                "late_commands": self.late_commands, "failsafe_active": int(failsafe),
                "failsafe_engagements": self.failsafe_engagements,
                "failsafe_steps_flown": self.failsafe_steps_flown, "unmeasured_steps": self.unmeasured_steps,
                **{f"injected_{kind}": n for kind, n in self.faults.counts.items()}}

    def publish_counts(self, k: int, failsafe: bool) -> None:
        """Status ``uavN: flight`` on /diagnostics, stamped k, whenever a counter changed."""
        counts = self.counts(failsafe)
        if counts == self.reported_counts:
            return
        self.reported_counts = counts
        level = diagnostics.ERROR if failsafe else diagnostics.WARN
        message = "command-loss failsafe: orbiting" if failsafe else "faults handled"
        self.diag_pub.publish(diagnostics.diagnostics_cdr(k, self.dt, [diagnostics.status(
            diagnostics.uav_status_name(self.index), level, message, {"step": k, **counts},
            hardware_id=f"uav{self.index + 1}")]))

    def finish(self) -> None:
        """Done (``run_nodes`` waits for the acknowledgements once every node of the process is)."""
        if self.finish_timer is not None:
            self.finish_timer.cancel()            # one call (destroy_node destroys it)
        if not self.done.done():
            counts = self.counts(False)
            self.get_logger().info(f"UAV {self.index + 1} finished: {self.agent.step_index} steps, "
                                   f"{self.agent.clamped_commands} commands clamped, {self.late_commands} late, "
                                   f"{self.ignored_commands} non-finite ignored, {self.refused_commands} refused, "
                                   f"{self.duplicate_commands} duplicate, {self.failsafe_steps_flown} steps "
                                   f"in failsafe, {self.unmeasured_steps} unmeasured; injected {self.faults.counts}; "
                                   f"all counts {counts}")
        self.finish_node()


def main(args=None) -> int:
    return run_node(UavNode, args)


if __name__ == "__main__":
    sys.exit(main())
