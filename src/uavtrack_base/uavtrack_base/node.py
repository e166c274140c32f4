"""The ``base_station`` node: EKF plus the centralized heading controller.

Start: once every UAV has reported its initial odometry and the estimate has its
expected subscribers, it publishes the initial estimate (step 0) and the
commands of step 1. Step k closes when every UAV's measurement and odometry of
step k are in (lockstep), or at ``system.deadline_fraction`` of the step in
realtime with whatever arrived (missing ones counted; later arrivals counted
late). Closing a step: EKF update with the UAVs that reported, publish the
estimate, diagnostics and markers, then predict and command step k+1.

Faults. Lockstep waits only for the *live* UAVs (``FleetView.live``:
those that reported the previous step) and at most ``system.step_timeout`` wall
seconds; then the step closes with the UAVs that reported, so a dead UAV costs
one timeout and is marked STALE in /diagnostics two steps after its last report.
Measurements are checked at the boundary (``validation``: non-finite, wrong
frame, past or future stamp, physically impossible range) and dropped with a
counted reason; the Tracker's NIS gate rejects outliers per UAV; P is guarded;
divergence is the windowed NIS test (``health``). Every count is in the
``base_station: filter`` status; every fault is also a logger warning.

A UAV lost before the run started (its process died during start-up) is named in
the read-write parameter ``absent_uavs`` (the orchestrator sets it; by hand:
``ros2 param set /base_station absent_uavs [2]``): the base starts without it,
places it from the scenario's initial state by dead reckoning, and waits for it
no longer, as for a UAV lost mid-run; if it reports later it is used again.
A UAV being restarted mid-run is named in ``respawning_uavs`` (lockstep): the base
waits for it at every step, without a step timeout, until the orchestrator clears
it (the UAV has caught up, or has not within its deadline).

Checkpoint: with ``checkpoint_file`` set (run_system --respawn sets it), the base writes its filter after
every closed step (``checkpoint``); a base configured with that file present resumes from it: it waits
for its UAVs' odometry of that step (their transient-local history), then sends the next commands.
Lockstep loses no step (the sim waits for the estimate); realtime skips the steps of the outage (the
filter predicts across them; their commands are missed).

Many targets (``Scenario.multi_target``): the filter is ``MultiTargetTracker`` (plan: predict the
tracks and choose the team's headings; update: every UAV's echoes of the step, ``/uavN/echoes``); a
step is closed as above, its echoes checked at the boundary as a whole (frame, stamp, a non-finite
echo drops the UAV's list); a UAV that did not report contributes no echoes (dead-reckoned receiver).
The base publishes ``/targets/tracks`` in place of the estimate (it closes the step), a covariance
ellipse and an id per track on /visualization, and the ``base_station: filter`` status with the
track counts and its plan and update times (``plan_ms``, ``update_ms``, ``step_ms``). Its checkpoint is the
track table (``checkpoint``).

A managed node (``uavtrack_msgs_py.lifecycle``): configure reads the scenario and creates the filter,
the controller and the endpoints; activate starts the run (or resumes it). While inactive it sends
no commands: in lockstep it closes no step (the run waits for it, as for a UAV); in realtime it goes
on filtering what arrives, its estimates and commands unpublished (the UAVs fly their failsafe).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from uavtrack_base import validation
from uavtrack_base.checkpoint import (
    Checkpoint,
    CheckpointError,
    read_checkpoint,
    restore_table,
    table_document,
    write_checkpoint,
)
from uavtrack_base.fleet import FleetView
from uavtrack_base.health import NisWindow
from uavtrack_core import ekf
from uavtrack_core.agents import Tracker
from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import clouds, conversions, diagnostics, endpoints, markers, qos, topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.lifecycle import MANAGED_PARAMETERS, ManagedNode
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.rates import WallRate
from uavtrack_msgs_py.runtime import kill_if_past, run_node
from uavtrack_msgs_py.stamps import stamp_step

NODE_PARAMETERS = ("min_estimate_subscribers", "absent_uavs", "respawning_uavs", "checkpoint_file",
                   *MANAGED_PARAMETERS)


class BaseStationNode(ManagedNode):
    def __init__(self):
        super().__init__("base_station")
        self.add_on_set_parameters_callback(self.on_set_parameters)

    def configure_node(self) -> None:
        self.scenario = sc = declare_scenario_parameters(self, extra_known=NODE_PARAMETERS)
        if sc.team.decentralized:
            raise ScenarioError("parameter 'team.architecture' is 'decentralized': a decentralized team has no base "
                                "station", "team.architecture")
        self.min_estimate_subscribers = declare_checked(
            self, "min_estimate_subscribers", 1, ParameterDescriptor(
                name="min_estimate_subscribers", read_only=True,
                description="subscribers /target/estimate must have before step 0 is published (the sim, "
                            "plus any monitor or recorder that must see every step)",
                additional_constraints="integer in [0, 100]",
                integer_range=[IntegerRange(from_value=0, to_value=100, step=1)]))
        self.dt, self.n = sc.dt, sc.n_uavs
        self.checkpoint_path, self.resume = self.declare_checkpoint()
        self.multi = sc.multi_target
        if self.multi:      # here, not at the top: its association's scipy.optimize is half a base's imports
            from uavtrack_core.multitarget.tracker import MultiTargetTracker
        self.tracker = MultiTargetTracker(sc, sc.controller, sc.seed) if self.multi else \
            Tracker(sc, sc.controller, sc.seed)
        self.last_tracks = self.tracker.snapshot() if self.multi else None
        self.update_seconds = 0.0
        self.fleet = FleetView(self.n, sc.uav_speed, sc.dt, sc.turn_limit)
        absent = declare_checked(self, "absent_uavs", Parameter.Type.INTEGER_ARRAY, ParameterDescriptor(
            name="absent_uavs", type=ParameterType.PARAMETER_INTEGER_ARRAY,
            description="UAV ids lost before the run started: the base starts without them, dead-reckons "
                        "them from their initial state and does not wait for them (unset: none)",
            additional_constraints=f"integer array of UAV ids in [1, {self.n}]"))
        self.mark_absent(absent)
        respawning = declare_checked(self, "respawning_uavs", Parameter.Type.INTEGER_ARRAY, ParameterDescriptor(
            name="respawning_uavs", type=ParameterType.PARAMETER_INTEGER_ARRAY,
            description="lockstep: UAV ids being restarted mid-run: the base waits for them at every step, "
                        "without a step timeout, until they are removed from this list (unset: none)",
            additional_constraints=f"integer array of UAV ids in [1, {self.n}]"))
        error = self.uav_ids_error("respawning_uavs", respawning or [])
        if error is not None:
            raise ScenarioError(error, "respawning_uavs")
        self.respawning = {int(i) - 1 for i in respawning or []}
        self.step = 0 if self.resume is None else self.resume.step + 1               # the step being collected (0: not started)
        # a restarted base: the last step its checkpoint folded in; the UAVs' history of it and of the steps
        # before is dropped unseen whenever it arrives (their writers can match this base after it resumed)
        self.folded_step = -1 if self.resume is None else self.resume.step
        self.blocking = (0, 0)      # (step, UAV) that try_close found still awaited last
        # step -> (tau, f, wall ns of its arrival here), or None: arrived but dropped at the boundary
        self.measurements: list[dict[int, tuple[float, float, int] | None]] = [{} for _ in range(self.n)]
        self.deadline_timer = None
        self.counts = {"missing": 0, "late": 0, "timeouts": 0}
        self.rejected = {reason: 0 for reason in validation.REASONS}
        self.rejected_step: list[str] = []      # "uavN:reason" of the step being collected
        self.nis_window = NisWindow(sc.nis_window, sc.divergence_probability)
        self.diverging = False
        self.stale = [False] * self.n
        self.noise_std = (float(np.sqrt(sc.delay_variance)), float(np.sqrt(sc.doppler_variance)))
        self.clock_step = 0

        self.estimate_pub = endpoints.publisher(self, PointCloud2 if self.multi else Odometry,
                                                topics.step_topic(self.multi), qos.CONTROL)
        self.diag_pub = endpoints.publisher(self, DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.viz_pub = endpoints.publisher(self, MarkerArray, topics.VISUALIZATION, qos.VISUALIZATION)
        self.marker_rate, self.link_rate = WallRate(sc.marker_rate), WallRate(sc.diagnostics_rate)
        self.drawn_tracks: set[int] = set()        # many targets: the track ids on the viewer's markers
        self.cmd_pubs = [endpoints.publisher(self, QuaternionStamped, topics.uav_topic(i, topics.UAV_CMD_HEADING),
                                             qos.CONTROL) for i in range(self.n)]
        # raw: the base reads the few fields it needs from the serialized messages (conversions.*_from_cdr)
        for i in range(self.n):
            endpoints.subscription(self, Odometry, topics.uav_topic(i, topics.UAV_ODOM),
                                   lambda data, i=i: self.on_odometry(i, data), qos.CONTROL, raw=True)
            if self.multi:
                endpoints.subscription(self, PointCloud2, topics.uav_topic(i, topics.UAV_ECHOES),
                                       lambda data, i=i: self.on_echoes(i, data), qos.CONTROL, raw=True)
            else:
                endpoints.subscription(self, Vector3Stamped, topics.uav_topic(i, topics.UAV_MEASUREMENT),
                                       lambda data, i=i: self.on_measurement(i, data), qos.CONTROL, raw=True)
        if sc.mode == "realtime":
            endpoints.subscription(self, ClockMsg, topics.CLOCK, self.on_clock, qos.CLOCK)
        self.start_timer = self.watchdog = None
        self.commands_sent_ns = 0
        self.step_started = time.monotonic()
        self.get_logger().info(f"base station configured: {self.n} UAVs, controller {sc.controller}, mode {sc.mode}")

    def activate_node(self) -> None:
        """The first time: wait for every UAV's initial odometry and start; again: resume the steps."""
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.watchdog is None:
            start = self.try_start if self.resume is None else self.try_resume
            self.start_timer = self.create_timer(0.02, start, clock=steady)
            self.watchdog = self.create_timer(0.05, self.on_watchdog, clock=steady)
            self.resume_started = time.monotonic()
            self.get_logger().info("base station active: " + (
                "waiting for every UAV's initial odometry" if self.resume is None else
                f"resuming after step {self.resume.step} from {self.checkpoint_path}: waiting for the UAVs' odometry"))
            return
        self.step_started = time.monotonic()      # the step timeout counts from here
        self.get_logger().info(f"base station active again at step {self.step}")
        if self.step > 0 and self.scenario.mode == "lockstep":
            self.try_close()

    def deactivate_node(self) -> None:
        if not self.done.done():
            self.get_logger().warn(f"base station inactive while collecting step {self.step}: no commands sent")

    # ---------------------------------------------------------------- parameters
    def declare_checkpoint(self) -> tuple[Path | None, Checkpoint | None]:
        """``checkpoint_file``: where to write the filter after every step, and the checkpoint found there
        to resume from (None: a fresh start); ScenarioError for one that cannot be read."""
        text = declare_checked(self, "checkpoint_file", "", ParameterDescriptor(
            name="checkpoint_file", type=ParameterType.PARAMETER_STRING, read_only=True,
            description="write the filter here after every closed step, and resume from it if it exists at "
                        "configure (a restarted base); empty: no checkpoint",
            additional_constraints="a file path, or empty"))
        if not text:
            return None, None
        try:
            return Path(text), read_checkpoint(Path(text))
        except CheckpointError as exc:
            raise ScenarioError(str(exc), "checkpoint_file") from exc

    def save_checkpoint(self, k: int) -> None:
        if self.checkpoint_path is None:
            return
        tr = self.tracker
        if self.multi:
            write_checkpoint(self.checkpoint_path, Checkpoint(
                step=k, state=[], covariance=[], counts=dict(self.counts), rejected=dict(self.rejected),
                covariance_repairs=tr.covariance_repairs, stale=list(self.stale),
                tracks=table_document(tr.table), next_id=tr.table.next_id))
            return
        write_checkpoint(self.checkpoint_path, Checkpoint(
            step=k, state=tr.state.tolist(), covariance=tr.covariance.tolist(), counts=dict(self.counts),
            rejected=dict(self.rejected), gated_total=tr.gated_total, covariance_repairs=tr.covariance_repairs,
            nis_window=list(self.nis_window.entries), diverging=self.diverging, stale=list(self.stale)))

    def restore(self, cp: Checkpoint) -> None:
        """The filter (many targets: the track table) as it was after step ``cp.step``."""
        tr = self.tracker
        if self.multi:
            restore_table(tr.table, cp.tracks or [], cp.next_id)
            tr.step_index, tr.covariance_repairs, tr.predicted = cp.step, cp.covariance_repairs, False
            self.counts.update(cp.counts)
            self.rejected.update(cp.rejected)
            self.stale = list(cp.stale) or self.stale
            self.last_tracks = tr.snapshot()
            return
        tr.state, tr.covariance, tr.step_index = cp.state_array, cp.covariance_array, cp.step
        tr.gated_total, tr.covariance_repairs = cp.gated_total, cp.covariance_repairs
        self.counts.update(cp.counts)
        self.rejected.update(cp.rejected)
        self.nis_window.entries.extend((float(n), int(d)) for n, d in cp.nis_window)
        self.diverging, self.stale = cp.diverging, list(cp.stale) or self.stale

    def uav_ids_error(self, name: str, ids) -> str | None:
        """Why ``ids`` is not a valid value of the UAV-list parameter ``name`` (None: valid)."""
        bad = [i for i in ids if not 1 <= i <= self.n]
        return f"{name}: there is no UAV {bad[0]} (UAV ids are 1..{self.n})" if bad else None

    def on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ("absent_uavs", "respawning_uavs"):
                error = self.uav_ids_error(parameter.name, list(parameter.value or []))
                if error is not None:
                    return SetParametersResult(successful=False, reason=error)
        for parameter in parameters:
            if parameter.name == "absent_uavs" and hasattr(self, "fleet"):
                self.mark_absent(parameter.value)
            elif parameter.name == "respawning_uavs" and hasattr(self, "respawning"):
                self.mark_respawning(parameter.value)
        return SetParametersResult(successful=True)

    def mark_respawning(self, ids) -> None:
        """Wait (lockstep, no step timeout) for the UAVs ``ids`` (1-based) being restarted; others as usual."""
        wanted = {int(i) - 1 for i in ids or []}
        for index in sorted(wanted - self.respawning):
            self.get_logger().warn(f"UAV {index + 1} is being respawned: waiting for it to catch up")
        for index in sorted(self.respawning - wanted):
            self.get_logger().info(f"UAV {index + 1} is no longer waited for as respawning")
        self.respawning = wanted
        if self.scenario.mode == "lockstep" and hasattr(self, "step"):
            self.try_close()

    def mark_absent(self, ids) -> None:
        """Take the UAVs ``ids`` (1-based) as lost before the run and start without them."""
        ids = sorted({int(i) for i in (ids or [])})
        error = self.uav_ids_error("absent_uavs", ids)
        if error is not None:
            raise ScenarioError(error, "absent_uavs")
        sc = self.scenario
        for uav_id in ids:
            index = uav_id - 1
            if index in self.fleet.absent:
                continue
            self.fleet.mark_absent(index, sc.uav_initial_positions[index], float(sc.uav_initial_headings[index]))
            self.get_logger().warn(f"UAV {uav_id} is absent (lost before the run started): placed by dead reckoning "
                                   f"from its initial state; not waited for")
        if ids and self.step == 0 and getattr(self, "start_timer", None) is not None:
            self.try_start()

    # ---------------------------------------------------------------- inputs
    def on_odometry(self, i: int, data: bytes) -> None:
        try:
            position, heading, k = conversions.uav_state_from_cdr(data, self.dt)
        except CdrError as exc:
            self.reject(i, self.step, "malformed", f"odometry ({exc})")
            return
        if not (np.all(np.isfinite(position)) and np.isfinite(heading)):
            self.reject(i, k, "nonfinite", "odometry")
            return
        self.fleet.report(i, k, position, heading)
        if self.step == 0:
            self.try_start()
        elif k == self.step:
            self.try_close()

    def on_measurement(self, i: int, data: bytes) -> None:
        arrived_ns = time.time_ns()
        try:
            tau, doppler, k, frame = conversions.measurement_from_cdr(data, self.dt)
        except CdrError as exc:
            self.reject(i, self.step, "malformed", f"measurement ({exc})")
            return
        if k <= self.folded_step:
            return                         # history of steps the checkpoint has folded in already
        reason = validation.check_arrival(tau, doppler, frame, k, topics.uav_frame(i), max(self.step, 1),
                                          self.scenario.future_steps)
        if reason is not None:
            self.reject(i, k, reason, "measurement", frame)
            if reason in ("nonfinite", "frame") and self.step <= k <= self.step + self.scenario.future_steps:
                self.measurements[i][k] = None     # it came: lockstep need not wait for it
                if k == self.step:
                    self.try_close()
            return
        self.measurements[i][k] = (tau, doppler, arrived_ns)
        if k == self.step:
            self.try_close()

    def on_echoes(self, i: int, data: bytes) -> None:
        """Many targets: UAV i's echoes of a step, kept as ``(values (E, 2), arrival ns)`` or dropped whole
        (``validation.check_arrival`` on the list's frame and stamp; any non-finite echo)."""
        arrived_ns = time.time_ns()
        try:
            values, k, frame = clouds.echoes_from_cdr(data, self.dt)
        except CdrError as exc:
            self.reject(i, self.step, "malformed", f"echoes ({exc})")
            return
        if k <= self.folded_step:
            return                         # history of steps the checkpoint has folded in already
        finite = bool(np.all(np.isfinite(values)))
        reason = validation.check_arrival(0.0 if finite else np.nan, 0.0, frame, k, topics.uav_frame(i),
                                          max(self.step, 1), self.scenario.future_steps)
        if reason is not None:
            self.reject(i, k, reason, "echoes", frame)
            if reason in ("nonfinite", "frame") and self.step <= k <= self.step + self.scenario.future_steps:
                self.measurements[i][k] = None     # it came: lockstep need not wait for it
                if k == self.step:
                    self.try_close()
            return
        self.measurements[i][k] = (values, arrived_ns)
        if k == self.step:
            self.try_close()

    def reject(self, i: int, k: int, reason: str, what: str, frame: str = "") -> None:
        """Drop a message at the boundary: count it by reason, log it (the first 10 of a reason, then every 100th)."""
        self.rejected[reason] += 1
        if reason == "past":
            self.counts["late"] += 1
        if k == self.step or reason in ("past", "future"):
            self.rejected_step.append(f"uav{i + 1}:{reason}")
        n = self.rejected[reason]
        if n <= 10 or n % 100 == 0:
            extra = f" (frame '{frame}', expected '{topics.uav_frame(i)}')" if reason == "frame" else ""
            stamped = "" if reason == "malformed" else f" stamped step {k}"     # a malformed one has no stamp
            self.get_logger().warn(f"dropped UAV {i + 1}'s {what}{stamped} while collecting step "
                                   f"{self.step}: {reason}{extra} [{n} {reason} so far]")

    def on_clock(self, msg: ClockMsg) -> None:
        self.clock_step = max(self.clock_step, stamp_step(msg.clock, self.dt))
        self.arm_deadline()

    def arm_deadline(self) -> None:
        """Realtime: once the sim's clock has reached the step being collected, close it at the deadline."""
        if self.step > 0 and self.resume is None and self.clock_step >= self.step and self.deadline_timer is None:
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
        if not self.active or self.step != 0 or not self.fleet.all_reported(0):
            return
        if self.estimate_pub.get_subscription_count() < self.min_estimate_subscribers:
            return
        self.start_timer.cancel()
        self.get_logger().info("graph complete: publishing the initial estimate and the first commands")
        self.publish_estimate(0)
        self.command_next(0)
        self.publish_reports(0, None, [])

    def try_resume(self) -> None:
        """A restarted base: once every UAV's odometry of the checkpoint's step is in and the estimate has its
        subscribers (or a step timeout has passed, or in realtime the sim's clock is seen), restore the
        filter and send the next commands (lockstep: and close the next step if it is in already);
        in realtime, predict across the steps the sim has gone on without it."""
        cp = self.resume
        if cp is None or not self.active:
            return
        waiting = [i for i in range(self.n) if i not in self.fleet.absent and not self.fleet.reported(i, cp.step)]
        timed_out = time.monotonic() - self.resume_started > self.scenario.step_timeout
        if self.scenario.mode == "lockstep" and waiting and not timed_out:
            return
        # as at the start: the estimate's readers (the sim, the orchestrator's monitor and recorder) must have
        # matched this new writer first, or a lockstep run can race to its end before they see a step of it
        if self.estimate_pub.get_subscription_count() < self.min_estimate_subscribers and not timed_out:
            return
        if self.scenario.mode == "realtime" and (self.clock_step == 0 or (waiting and not timed_out)):
            return
        self.start_timer.cancel()
        self.resume = None
        self.restore(cp)
        k = cp.step
        skipped = max(0, self.clock_step - 1 - k) if self.scenario.mode == "realtime" else 0
        for _ in range(skipped):         # the steps the run went on without the base: prediction only
            tr = self.tracker
            tr.state, tr.covariance = ekf.predict(tr.state, tr.covariance, self.scenario.transition,
                                                  self.scenario.process_noise)
            tr.step_index += 1
        k += skipped
        self.counts["outage_steps"] = self.counts.get("outage_steps", 0) + skipped
        self.get_logger().warn(f"resumed after step {cp.step} from {self.checkpoint_path}"
                               + (f"; {skipped} steps passed without the base (predicted only)" if skipped else ""))
        if not skipped:
            self.publish_estimate(k)     # the sim may be waiting for it (lockstep)
        self.command_next(k)
        if self.scenario.mode == "lockstep":
            # the UAVs may have flown the next step before the old base died: its measurements and odometry
            # came in with their history while resuming, and no other message will come to close it
            self.try_close()

    def try_close(self) -> None:
        """Close step k once the measurement (or its rejection) and odometry of every UAV it waits for are
        in: the live ones in lockstep (none live: the step timeout closes it), all of them in realtime.

        Called on every message, so the scan starts at the UAV that held the step up last time
        (``blocking``) and wraps around: a UAV still awaited ends it at once, and 2N messages a step
        cost O(N), not O(N^2)."""
        k = self.step
        lockstep = self.scenario.mode == "lockstep"
        if k == 0 or (lockstep and not self.active) or self.resume is not None:
            return
        start = self.blocking[1] if self.blocking[0] == k else 0
        for i in (*range(start, self.n), *range(start)):
            if not self.arrived(i, k) and (not lockstep or self.awaits(i, k)):
                self.blocking = (k, i)
                return
        if not lockstep or any(self.awaits(i, k) for i in range(self.n)):
            self.close_step(k)

    def arrived(self, i: int, k: int) -> bool:
        return k in self.measurements[i] and self.fleet.reported(i, k)

    def waited_for(self, k: int) -> list[int]:
        """Lockstep: the live UAVs and the ones being respawned."""
        return [i for i in range(self.n) if self.awaits(i, k)]

    def awaits(self, i: int, k: int) -> bool:
        """Whether lockstep step k waits for UAV i: live, or being respawned (and not absent)."""
        return self.fleet.is_live(i, k) or (i in self.respawning and i not in self.fleet.absent)

    def on_watchdog(self) -> None:
        """Lockstep: close the step without the UAVs still missing once ``system.step_timeout`` has passed
        (not while a UAV being respawned is among them)."""
        if (self.scenario.mode == "lockstep" and self.active and self.resume is None and self.step > 0
                and not self.done.done()
                and time.monotonic() - self.step_started > self.scenario.step_timeout
                and not any(i in self.respawning for i in self.waited_for(self.step)
                            if not self.arrived(i, self.step))):
            self.on_step_timeout()

    def on_step_timeout(self) -> None:
        self.cancel_deadline()
        if self.step > 0 and not self.done.done():
            k = self.step
            waiting = [i + 1 for i in self.fleet.live(k)
                       if not (k in self.measurements[i] and self.fleet.reported(i, k))]
            self.counts["timeouts"] += 1
            self.get_logger().warn(f"step {k}: no data from UAV(s) {waiting} within "
                                   f"{self.scenario.step_timeout:g} s; closing the step without them")
            self.close_step(k)

    def close_step(self, k: int) -> None:
        kill_if_past(self, k)
        self.cancel_deadline()
        if self.multi:
            result, used, newest_arrival_ns = self.update_targets(k)
        else:
            result, used, newest_arrival_ns = self.update_target(k)
        self.save_checkpoint(k)         # before anything of step k goes out: a restart resumes after it
        # the estimate first (it releases the sim), then the commands, then the reports off the critical path
        self.publish_estimate(k)
        last = k >= self.scenario.steps
        if not last:
            self.command_next(k)
        self.publish_reports(k, result, used, newest_arrival_ns)
        self.rejected_step = []
        if last:
            self.finish()
        elif self.scenario.mode == "lockstep":
            self.try_close()   # data of step k+1 may already be in, and dead UAVs are not waited for

    def update_targets(self, k: int):
        """Many targets: the tracker's update of step k with the echoes of the UAVs that reported it;
        (StepTracks, the UAVs used, the newest echoes' arrival)."""
        positions, headings = self.fleet.states_at(k)
        echoes, used, newest_arrival_ns = [], [], 0
        for i in range(self.n):
            kept = self.measurements[i].get(k) if self.fleet.reported(i, k) else None
            echoes.append(np.zeros((0, 2)) if kept is None else kept[0])
            if kept is not None:
                used.append(i)
                newest_arrival_ns = max(newest_arrival_ns, kept[1])
            self.measurements[i] = {s: m for s, m in self.measurements[i].items() if s > k}
        self.counts["missing"] += self.n - len(used)
        repairs = self.tracker.covariance_repairs
        started = time.perf_counter()
        self.last_tracks = self.tracker.update(echoes, positions, headings, used)
        self.update_seconds = time.perf_counter() - started
        if self.tracker.covariance_repairs > repairs:
            self.get_logger().warn(f"step {k}: a track's covariance was not positive definite; repaired "
                                   f"[{self.tracker.covariance_repairs} so far]")
        return self.last_tracks, used, newest_arrival_ns

    def update_target(self, k: int):
        """The EKF update of step k with the UAVs' measurements: (its result, the UAVs used, the newest
        measurement's arrival)."""
        arrived = [i for i in range(self.n) if self.measurements[i].get(k) is not None and self.fleet.reported(i, k)]
        z = np.full(2 * self.n, np.nan)
        positions = np.zeros((self.n, 2))
        headings = np.zeros(self.n)
        newest_arrival_ns = 0
        used = []
        for i in arrived:
            tau, doppler, arrival_ns = self.measurements[i][k]
            positions[i], headings[i] = self.fleet.state_at(i, k)
            speed = validation.speed_limit(self.scenario, k)
            if validation.check_range(tau, doppler, positions[i], *self.noise_std, speed,
                                      self.scenario.uav_speed) is not None:
                self.reject(i, k, "range", "measurement")
                continue
            z[i], z[self.n + i] = tau, doppler
            used.append(i)
            newest_arrival_ns = max(newest_arrival_ns, arrival_ns)
        self.counts["missing"] += self.n - len(used)
        for i in range(self.n):
            self.measurements[i] = {s: m for s, m in self.measurements[i].items() if s > k}
        repairs = self.tracker.covariance_repairs
        result = self.tracker.update(z, positions, headings, np.array(used, dtype=int))
        gated = self.tracker.last_gated.tolist()
        if gated:
            self.get_logger().warn(f"step {k}: NIS gate rejected UAV(s) {[g + 1 for g in gated]} "
                                   f"[{self.tracker.gated_total} gated so far]")
        if self.tracker.covariance_repairs > repairs:
            self.get_logger().warn(f"step {k}: covariance was not positive definite; repaired "
                                   f"[{self.tracker.covariance_repairs} so far]")
        self.nis_window.push(result.nis, 2 * len(result.used))
        diverging = self.nis_window.diverging()
        if diverging != self.diverging:
            self.diverging = diverging
            detail = (f"NIS over the last {self.nis_window.window} steps {self.nis_window.total:.1f} "
                      f"vs threshold {self.nis_window.threshold():.1f}")
            # rclpy refuses one call site logging at two severities: one call per severity
            if diverging:
                self.get_logger().error(f"step {k}: filter DIVERGING: {detail}")
            else:
                self.get_logger().info(f"step {k}: filter consistent again: {detail}")
        return result, [int(i) for i in result.used], newest_arrival_ns

    def command_next(self, k: int) -> None:
        """Predict to step k+1, choose its headings and send them."""
        positions, headings = self.fleet.states_at(k)
        # plan for the UAVs that can still measure: a lost one's phantom measurements would mislead it
        lost = [i for i in range(self.n) if i in self.fleet.absent
                or self.fleet.staleness(i, k) >= diagnostics.STALE_STEPS]
        active = [i for i in range(self.n) if i not in lost] if lost else None
        controller = self.tracker.controller
        faults = getattr(controller, "faults", 0)        # the team controller of many targets counts none
        decision = self.tracker.plan(positions, headings, active)
        if getattr(controller, "faults", 0) > faults and (controller.faults <= 10 or controller.faults % 100 == 0):
            self.get_logger().warn(f"step {k + 1}: {controller.last_fault}; every UAV holds its heading "
                                   f"[{controller.faults} controller faults so far]")
        self.fleet.sent(k + 1, decision.headings)
        for i, pub in enumerate(self.cmd_pubs):
            pub.publish(conversions.command_cdr(float(decision.headings[i]), k + 1, self.dt))
        self.commands_sent_ns = time.time_ns()
        self.step = k + 1
        self.step_started = time.monotonic()
        if self.scenario.mode == "realtime":
            self.arm_deadline()

    def publish_estimate(self, k: int) -> None:
        tr = self.tracker
        if self.multi:
            t = self.last_tracks
            self.estimate_pub.publish(clouds.tracks_cdr(t.ids, t.states, t.covariances, t.confirmed, k, self.dt))
            return
        self.estimate_pub.publish(conversions.estimate_cdr(tr.state, tr.covariance, k, self.dt))

    def publish_reports(self, k: int, result, used, newest_arrival_ns: int = 0) -> None:
        """/diagnostics and /visualization of step k (after its commands have gone out)."""
        if self.multi:
            self.publish_targets_reports(k, result, used, newest_arrival_ns)
            return
        tr = self.tracker
        values = {
            "step": k,
            "nis": result.nis if result is not None else 0.0,
            "nis_dof": 2 * len(used),
            "trace_p": float(np.trace(tr.covariance)),
            "used_uavs": ",".join(str(i + 1) for i in used),
            "missing_this_step": (self.n - len(used)) if result is not None else 0,
            "missing_total": self.counts["missing"],
            "late_total": self.counts["late"],
            "timeouts_total": self.counts["timeouts"],
            "gated_uavs": ",".join(str(i + 1) for i in (self.tracker.last_gated.tolist() if result is not None else [])),
            "gated_total": tr.gated_total,
            "rejected_this_step": ",".join(self.rejected_step) if result is not None else "",
            **{f"rejected_{reason}_total": count for reason, count in self.rejected.items()},
            "covariance_repairs_total": tr.covariance_repairs,
            "nis_window_normalised": self.nis_window.mean_normalised,
            "diverging": int(self.diverging),
            "measurement_to_command_ms": (self.commands_sent_ns - newest_arrival_ns) / 1e6
            if newest_arrival_ns and self.commands_sent_ns > newest_arrival_ns else 0.0,
            "plan_ms": tr.plan_seconds * 1e3,
            "controller_faults_total": tr.controller.faults,
            "controller_last_fault": tr.controller.last_fault or "",
            "controller_clamped_total": tr.controller.clamped,
            "state_covariance": diagnostics.covariance_text(tr.covariance),
        }
        level = diagnostics.OK if (result is None or len(used) == self.n) else diagnostics.WARN
        message = f"step {k}: {len(used)}/{self.n} UAVs" if result is not None else "initial"
        if self.diverging:
            level, message = diagnostics.ERROR, message + ", diverging"
        statuses = [diagnostics.status(diagnostics.FILTER_STATUS, level, message, values), *self.link_statuses(k)]
        self.diag_pub.publish(diagnostics.diagnostics_cdr(k, self.dt, statuses))
        if self.markers_due(k):
            positions, headings = self.fleet.states_at(k)
            self.viz_pub.publish(markers.base_markers_cdr(tr.state, tr.covariance, positions, headings, k, self.dt))

    def publish_targets_reports(self, k: int, tracks, used, newest_arrival_ns: int) -> None:
        """Many targets: the filter status (track counts, plan and update times) and the tracks' markers."""
        tr, t = self.tracker, self.last_tracks
        closed = tracks is not None
        values = {
            "step": k, "tracks": len(t.ids), "confirmed_tracks": int(np.count_nonzero(t.confirmed)),
            "born_this_step": ",".join(str(b) for b in t.born), "deleted_this_step": ",".join(str(d) for d in t.deleted),
            "used_uavs": ",".join(str(i + 1) for i in used),
            "missing_this_step": (self.n - len(used)) if closed else 0,
            "missing_total": self.counts["missing"], "late_total": self.counts["late"],
            "timeouts_total": self.counts["timeouts"],
            "rejected_this_step": ",".join(self.rejected_step) if closed else "",
            **{f"rejected_{reason}_total": count for reason, count in self.rejected.items()},
            "covariance_repairs_total": tr.covariance_repairs,
            "measurement_to_command_ms": (self.commands_sent_ns - newest_arrival_ns) / 1e6
            if newest_arrival_ns and self.commands_sent_ns > newest_arrival_ns else 0.0,
            "plan_ms": tr.plan_seconds * 1e3,
            "update_ms": self.update_seconds * 1e3 if closed else 0.0,
            "step_ms": (tr.plan_seconds + self.update_seconds) * 1e3 if closed else 0.0,
        }
        level = diagnostics.OK if (not closed or len(used) == self.n) else diagnostics.WARN
        message = (f"step {k}: {len(used)}/{self.n} UAVs, {values['confirmed_tracks']} confirmed tracks" if closed
                   else "initial")
        statuses = [diagnostics.status(diagnostics.FILTER_STATUS, level, message, values), *self.link_statuses(k)]
        self.diag_pub.publish(diagnostics.diagnostics_cdr(k, self.dt, statuses))
        if self.markers_due(k):
            positions, headings = self.fleet.states_at(k)
            deleted = sorted(self.drawn_tracks - set(np.asarray(t.ids).tolist()))
            self.viz_pub.publish(markers.tracks_markers_cdr(t, positions, headings, k, self.dt, deleted))
            self.drawn_tracks = set(np.asarray(t.ids).tolist())

    def markers_due(self, k: int) -> bool:
        """Whether step k's markers go out: someone subscribes, and ``system.marker_rate`` allows (the first
        step reported and the last always)."""
        return self.viz_pub.get_subscription_count() > 0 and self.marker_rate.due(force=k >= self.scenario.steps)

    def link_statuses(self, k: int) -> list:
        """Each UAV link's status at step k (STALE after ``diagnostics.STALE_STEPS`` steps without a report):
        all of them at ``system.diagnostics_rate`` (the first step and the last always), else only those
        whose level changed (none: the array holds the filter status alone)."""
        changed = [i for i in range(self.n)
                   if (self.fleet.staleness(i, k) >= diagnostics.STALE_STEPS) != self.stale[i]]
        every = self.link_rate.due(force=k >= self.scenario.steps)
        statuses = []
        for i in range(self.n) if every else changed:
            stale = self.fleet.staleness(i, k)
            if i in changed:
                self.stale[i] = not self.stale[i]
                if self.stale[i]:
                    self.get_logger().warn(f"step {k}: UAV {i + 1} is stale (last report step "
                                           f"{self.fleet.last_step[i]}); tracking with the others")
                else:
                    self.get_logger().info(f"step {k}: UAV {i + 1} reports again; its measurements are used")
            statuses.append(diagnostics.status(
                diagnostics.link_status_name(i),
                diagnostics.STALE if stale >= diagnostics.STALE_STEPS else diagnostics.OK,
                "stale" if stale >= diagnostics.STALE_STEPS else "ok",
                {"last_step": self.fleet.last_step[i], "staleness_steps": stale}))
        return statuses

    def finish(self) -> None:
        if not self.done.done():
            rejected = ", ".join(f"{n} {reason}" for reason, n in self.rejected.items())
            self.get_logger().info(f"base station finished: {self.step} steps, "
                                   f"{self.counts['missing']} missing, {self.counts['late']} late, "
                                   f"{self.counts['timeouts']} step timeouts, "
                                   f"{getattr(self.tracker, 'gated_total', 0)} gated, "
                                   f"dropped: {rejected}, {self.tracker.covariance_repairs} covariance repairs")
        self.finish_node()


def preload() -> None:
    """What configure imports (the NIS window's scipy.special, the many-targets tracker), loaded before a
    start gate: a warm spare's configure then imports nothing (0.4-0.8 s on a loaded machine)."""
    import scipy.special  # noqa: F401

    import uavtrack_core.multitarget.tracker  # noqa: F401


def main(args=None) -> int:
    return run_node(BaseStationNode, args, preload=preload)


if __name__ == "__main__":
    sys.exit(main())
