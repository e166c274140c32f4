"""The ``sim`` node: the target's truth, the illuminator and the simulated clock.

Many targets (``Scenario.multi_target``): every present target's truth (``TargetsTruth``) on
``/targets/truth`` and a sphere per target on /visualization; the base's ``/targets/tracks`` closes a
step in place of its estimate (``topics.step_topic``).

Decentralized (``team.architecture``): there is no base; step k closes when every UAV's own
``/uavN/estimate`` of step k has arrived, or after twice ``system.step_timeout`` wall seconds without
the missing ones: those are silent (dead, say) and awaited again only once an estimate of theirs arrives.

Lockstep: publishes step 0, then advances to step k+1 as soon as the base's
estimate of step k arrives (the step's loop has closed). Realtime: once the base
has published its initial estimate, advances every ``dt / rate`` wall seconds
whatever the others do. It finishes after the base's estimate of the last step
(lockstep) or one step after the last truth (realtime).

A managed node (``uavtrack_msgs_py.lifecycle``): configure reads the scenario and creates its
endpoints; activate publishes step 0 (the first time); while inactive it holds the clock (an
estimate that arrives meanwhile is acted on at the next activate; realtime ticks are skipped).

Checkpoint: with ``checkpoint_file`` set (run_system --respawn sets it), the sim writes the truth (every
target's, with many), its step and the truth streams' states after every step (``checkpoint``); a sim configured with
that file present resumes from it: activate publishes that step again, and the base's estimate of it
(transient-local) releases the next. In realtime it first draws, unpublished, the steps that passed
while it was dead (the truth stays the fault-free run's) and goes on from the one due now.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from uavtrack_core.agents import TargetTruth
from uavtrack_core.multitarget.scene import TargetsTruth
from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import clouds, conversions, endpoints, markers, qos, topics
from uavtrack_msgs_py.cdr import CdrError, CdrReader
from uavtrack_msgs_py.lifecycle import MANAGED_PARAMETERS, ManagedNode
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.rates import WallRate
from uavtrack_msgs_py.runtime import kill_if_past, run_node
from uavtrack_msgs_py.stamps import nanoseconds_step, stamp_step
from uavtrack_sim.checkpoint import SimCheckpoint, SimCheckpointError, read_sim_checkpoint, write_sim_checkpoint


class SimNode(ManagedNode):
    def __init__(self):
        super().__init__("sim")

    def configure_node(self) -> None:
        self.scenario = declare_scenario_parameters(self, extra_known=(*MANAGED_PARAMETERS, "checkpoint_file"))
        sc = self.scenario
        self.dt = sc.dt
        self.multi = sc.multi_target
        self.truth = TargetsTruth(sc, sc.seed) if self.multi else TargetTruth(sc, sc.seed)
        self.checkpoint_path, self.resume = self.declare_checkpoint()
        self.started_unix_s: float | None = None
        self.shown_targets = np.zeros(0, dtype=int)        # many targets: the ids drawn last
        if self.resume is not None:
            self.restore(self.resume)
        self.published_first = False
        self.held_estimate: int | None = None     # the step of an estimate that came while inactive
        self.clock_pub = endpoints.publisher(self, ClockMsg, topics.CLOCK, qos.CLOCK)
        self.truth_pub = endpoints.publisher(self, PointCloud2 if self.multi else Odometry,
                                             topics.truth_topic(self.multi), qos.CONTROL)
        self.viz_pub = endpoints.publisher(self, MarkerArray, topics.VISUALIZATION, qos.VISUALIZATION)
        self.marker_rate = WallRate(sc.marker_rate)
        self.team_estimates: dict[int, set] = {}   # decentralized: step -> the UAVs whose estimate is in
        self.silent: set[int] = set()              # decentralized: UAVs no longer awaited
        self.waiting_since = time.monotonic()
        if sc.team.decentralized:
            self.create_timer(0.1, self.check_team, clock=Clock(clock_type=ClockType.STEADY_TIME))
            for i in range(sc.n_uavs):
                endpoints.subscription(self, Odometry, topics.uav_topic(i, topics.UAV_ESTIMATE),
                                       lambda msg, i=i: self.on_team_estimate(i, msg), qos.CONTROL)
        else:
            # only the stamp is needed: the raw bytes' header (an rclpy Odometry cost 72 covariance floats a step)
            closing = (PointCloud2, topics.TARGETS_TRACKS) if self.multi else (Odometry, topics.TARGET_ESTIMATE)
            endpoints.subscription(self, *closing, self.on_closing, qos.CONTROL, raw=True)
        self.started = False
        self.timer = None
        self.get_logger().info(
            f"sim configured: {sc.steps} steps of {sc.dt} s, mode {sc.mode}"
            + (f" at rate {sc.rate}" if sc.mode == "realtime" else ""))

    def declare_checkpoint(self) -> tuple[Path | None, SimCheckpoint | None]:
        """``checkpoint_file``: where to write the truth after every step, and the checkpoint found there
        (None: a fresh start); ScenarioError for one that cannot be read or is of the other kind (one target,
        many)."""
        text = declare_checked(self, "checkpoint_file", "", ParameterDescriptor(
            name="checkpoint_file", type=ParameterType.PARAMETER_STRING, read_only=True,
            description="write the truth here after every step, and resume from it if it exists at configure "
                        "(a restarted sim); empty: no checkpoint",
            additional_constraints="a file path, or empty"))
        if not text:
            return None, None
        try:
            checkpoint = read_sim_checkpoint(Path(text))
        except SimCheckpointError as exc:
            raise ScenarioError(str(exc), "checkpoint_file") from exc
        count = self.scenario.targets.count if self.multi else 1
        if checkpoint is not None and ((checkpoint.targets is not None) != self.multi
                                       or len(checkpoint.targets or [None]) != count):
            raise ScenarioError(f"checkpoint {text} is not of this scenario's {count} target(s)", "checkpoint_file")
        return Path(text), checkpoint

    def restore(self, cp: SimCheckpoint) -> None:
        """The truth as it was after step ``cp.step``: its states, its step and its streams."""
        self.truth.step_index = cp.step
        self.started_unix_s = cp.started_unix_s
        if self.multi:
            self.truth.states = np.array([t["state"] for t in cp.targets], dtype=float)
            for rng, target in zip(self.truth.rngs, cp.targets):
                rng.bit_generator.state = target["stream"]
            self.shown_targets = np.array(cp.shown or [], dtype=int)
            return
        self.truth.state = np.array(cp.state, dtype=float)
        self.truth.rng.bit_generator.state = cp.stream

    def save_checkpoint(self) -> None:
        if self.checkpoint_path is None:
            return
        truth = self.truth
        if self.multi:
            targets = [{"state": state.tolist(), "stream": rng.bit_generator.state}
                       for state, rng in zip(truth.states, truth.rngs)]
            write_sim_checkpoint(self.checkpoint_path, SimCheckpoint(
                truth.step_index, [], {}, self.started_unix_s, targets=targets,
                shown=np.asarray(self.shown_targets, dtype=int).tolist()))
            return
        write_sim_checkpoint(self.checkpoint_path, SimCheckpoint(
            truth.step_index, truth.state.tolist(), truth.rng.bit_generator.state, self.started_unix_s))

    def activate_node(self) -> None:
        if not self.published_first and self.resume is not None:
            self.published_first = True
            self.resume_run()
        if not self.published_first:
            self.published_first = True
            self.publish_step()
            self.get_logger().info("sim active: step 0 published; waiting for the base's initial estimate")
        if self.held_estimate is not None:
            k, self.held_estimate = self.held_estimate, None
            self.act_on_estimate(k)

    def resume_run(self) -> None:
        """A restarted sim: publish the checkpoint's step again (lockstep: the base's estimate of it releases
        the next); realtime: first draw the steps that passed meanwhile, then tick on from the one due."""
        sc, k = self.scenario, self.truth.step_index
        if sc.mode == "realtime" and self.started_unix_s is not None:
            period = self.dt / sc.rate
            due = min(sc.steps, int(math.floor((time.time() - self.started_unix_s) / period)))
            while self.truth.step_index < due:
                self.truth.step()
            self.started = True
            self.timer = self.create_timer(period, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.publish_step()
        self.get_logger().info(f"sim resumed after step {k} from {self.checkpoint_path}: step "
                               f"{self.truth.step_index} published ({self.truth.step_index - k} drawn unpublished)")

    def publish_step(self) -> None:
        k = self.truth.step_index
        self.save_checkpoint()
        self.clock_pub.publish(conversions.clock_cdr(k, self.dt))
        if self.multi:
            ids = self.truth.alive
            states = self.truth.states[ids]
            self.truth_pub.publish(clouds.targets_truth_cdr(ids, states, k, self.dt))
            if self.markers_due(k):
                gone = np.setdiff1d(self.shown_targets, ids).tolist()
                self.viz_pub.publish(markers.targets_markers_cdr(ids, states, gone, k, self.dt))
                self.shown_targets = ids
            return
        self.truth_pub.publish(conversions.truth_cdr(self.truth.state, k, self.dt))
        if self.markers_due(k):
            self.viz_pub.publish(markers.target_markers_cdr(self.truth.state, k, self.dt))

    def markers_due(self, k: int) -> bool:
        """Whether step k's markers go out: someone subscribes, and ``system.marker_rate`` allows (the first
        step published and the last always)."""
        return self.viz_pub.get_subscription_count() > 0 and self.marker_rate.due(force=k == self.scenario.steps)

    def advance(self) -> None:
        if self.truth.step_index >= self.scenario.steps:
            return
        kill_if_past(self, self.truth.step_index + 1)
        self.truth.step()
        self.publish_step()

    def on_closing(self, data: bytes) -> None:
        """The base's serialized message that closes step k (the estimate, or with many targets
        /targets/tracks): its header's stamp."""
        try:
            stamp, _frame = CdrReader(data).header()
        except CdrError as exc:
            name = topics.TARGETS_TRACKS if self.multi else topics.TARGET_ESTIMATE
            self.get_logger().warn(f"dropped a malformed {name} message ({exc})", throttle_duration_sec=5.0)
            return
        self.on_step_closed(nanoseconds_step(stamp, self.dt))

    def on_team_estimate(self, index: int, msg: Odometry) -> None:
        """Decentralized: the step closes with the last awaited UAV's estimate of it."""
        k = stamp_step(msg.header.stamp, self.dt)
        self.silent.discard(index)
        self.team_estimates.setdefault(k, set()).add(index)
        self.check_team()

    def check_team(self) -> None:
        """Close the current step once every UAV not silent has sent its estimate, or after the timeout."""
        if self.done.done():
            return
        k = self.truth.step_index
        heard = self.team_estimates.get(k, set())
        missing = set(range(self.scenario.n_uavs)) - heard - self.silent
        # step 0 waits for the whole team (start-up); a later step twice the step timeout at most: the live
        # UAVs wait one step timeout for a dead peer before they close the step themselves
        patience = 2.0 * self.scenario.step_timeout
        if missing and (k == 0 or time.monotonic() - self.waiting_since < patience):
            return
        if missing:
            self.silent |= missing
            self.get_logger().warn(f"step {k}: no estimate from UAV(s) {', '.join(str(i + 1) for i in sorted(missing))} "
                                   f"for {patience:g} s: going on without them")
        self.team_estimates = {s: h for s, h in self.team_estimates.items() if s > k}
        self.waiting_since = time.monotonic()
        self.on_step_closed(k)

    def on_step_closed(self, k: int) -> None:
        if not self.active:          # the clock is held: act on the newest estimate once active again
            self.held_estimate = k if self.held_estimate is None else max(self.held_estimate, k)
            return
        self.act_on_estimate(k)

    def act_on_estimate(self, k: int) -> None:
        if self.scenario.mode == "lockstep":
            if k == self.truth.step_index:
                if k >= self.scenario.steps:
                    self.finish()
                else:
                    self.advance()
            return
        if not self.started and k == 0:
            self.started = True
            self.started_unix_s = time.time()
            self.save_checkpoint()
            period = self.dt / self.scenario.rate
            self.timer = self.create_timer(period, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.get_logger().info(f"realtime: a step every {period:.4f} s")
        if k >= self.scenario.steps:
            self.finish()

    def on_tick(self) -> None:
        if not self.active:
            return
        if self.truth.step_index < self.scenario.steps:
            self.advance()
        elif self.timer is not None:
            # one more step for the base's last estimate to arrive; then stop regardless
            self.timer.cancel()
            self.timer = self.create_timer(self.dt / self.scenario.rate, self.finish,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def finish(self) -> None:
        if not self.done.done():
            self.get_logger().info(f"sim finished after step {self.truth.step_index}")
        self.finish_node()


def main(args=None) -> int:
    return run_node(SimNode, args)


if __name__ == "__main__":
    sys.exit(main())
