"""The ``uav`` node of UAV N in a decentralized team (namespace ``/uavN``; no base station).

Each UAV runs its own EKF over the target (``decentralized.fusion.Fusion``) and chooses its own
heading (``decentralized.planning``), the code the offline ``simulate_team`` runs. Lockstep step k,
once the truth of step k is in:

1. the step's links: the topology (``team.links``; range links at the peers' odometry of step k - 1)
   and this UAV's losses of its incoming links (its own stream), the peers it hears;
2. ``team.best_response_rounds`` rounds: round 1 on the peers' records of step k - 1, round r > 1 once
   the intents of round r - 1 of every peer it hears are in; each round's intent goes out on
   ``/uavN/intent``;
3. it flies the last round's heading, measures, publishes its odometry and its first packet on
   ``/uavN/peer`` (its own record of step k, its relays and its catch-up records); ``team.relay_rounds`` - 1 more packets
   follow, each once the peers' packets of the round before are in, with the records first seen there
   (a peer's packets arrive in the order it sent them: the n-th of a step is round n);
4. once the last round's packets of every peer it hears are in, it closes the step and publishes its
   estimate (``/uavN/estimate``, which the sim waits for) and a ``uavN: team`` status on /diagnostics
   (peers heard, records fused, late, duplicates, stale).

Messages from a peer whose link is lost this step are dropped on arrival. A peer that has sent nothing
for ``system.step_timeout`` wall seconds while awaited (it died, or its process stalls) is left out of
the step and counted silent: it is no longer awaited until a message from it arrives again (a UAV that
hears nobody goes on with its own measurements). Without faults no timeout fires and the run equals
the offline one. A respawned member (``resume_*`` parameters, from its last odometry) rejoins from a
peer's estimate (``rejoin_team``). Configure refuses a centralized scenario (``team.architecture``).

Realtime (``system.mode``): the sim's clock runs whatever the members do, so a step's phases wait for the
peers only until ``system.deadline_fraction`` of the step (``dt / rate`` wall seconds) has passed since the
member began it, and then go on with what is in: the peers missing are counted (``missed``) and their
packets of that step, when they come, are fused late at the next close (an out-of-sequence update by
re-filtering, counted in ``fused_late``; older than the history: ``stale``); an intent that comes after its
step was flown is dropped and counted (``late_intents``). A member behind the clock (the truth of a later
step is in already: its process could not keep up) flies the step holding its heading and waits for
nobody, so that it catches up (``behind_steps``). Range links use the peers' last odometry heard.
A packet from a peer that was left out by a timeout, or not waited for because it was silent (lockstep),
is fused late likewise; any other packet of a closed step (a link lost that step) is dropped.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import PointCloud2

from uavtrack_core.agents import UavAgent
from uavtrack_core.angles import yaw_through_quaternion
from uavtrack_core.decentralized.fusion import Fusion, Record
from uavtrack_core.decentralized.links import Gaps, LinkLoss, adjacency, catch_up_records, isolate
from uavtrack_core.decentralized.planning import Intent, Planner, respond
from uavtrack_core.decentralized.simulation import fresh_records, initial_knowledge, known_neighbours
from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import conversions, diagnostics, endpoints, peers, qos, topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.lifecycle import MANAGED_PARAMETERS, ManagedNode
from uavtrack_msgs_py.parameters import declare_checked, declare_scenario_parameters
from uavtrack_msgs_py.runtime import kill_if_past, run_node
from uavtrack_uav.resume import RESUME_PARAMETERS, declare_resume


@dataclass
class Rejoin:
    """A respawned member's way back: last seen after step ``after``; the peers' newest estimates heard
    (peer -> (step, state, full covariance))."""

    after: int
    since: float
    offers: dict = field(default_factory=dict)
    subscription: object = None


class MemberNode(ManagedNode):
    def __init__(self):
        super().__init__("uav")

    def configure_node(self) -> None:
        self.scenario = sc = declare_scenario_parameters(self, extra_known=("uav_id",) + RESUME_PARAMETERS
                                                         + MANAGED_PARAMETERS)
        if not sc.team.decentralized:
            raise ScenarioError("parameter 'team.architecture' is 'centralized': this node is a member of a "
                                "decentralized team (uavtrack_uav.node flies for a base station)", "team.architecture")
        from_ns = topics.uav_index_from_namespace(self.get_namespace())
        uav_id = declare_checked(self, "uav_id", (from_ns + 1) if from_ns is not None else 1, ParameterDescriptor(
            name="uav_id", description="which UAV of the scenario this node flies (1..N); defaults to K of /uavK",
            additional_constraints=f"integer in [1, {sc.n_uavs}]", read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=max(sc.n_uavs, 1), step=1)]))
        if not 1 <= uav_id <= sc.n_uavs:
            raise ScenarioError(f"parameter 'uav_id' is {uav_id}; allowed: integer in [1, {sc.n_uavs}]", "uav_id")
        self.index, self.dt, team = uav_id - 1, sc.dt, sc.team
        self.agent = UavAgent(sc, self.index, sc.seed)
        self.fusion = Fusion(sc, sc.seed, self.index)
        self.planner = Planner(sc)
        self.loss = LinkLoss(team.link_loss_probability, sc.seed, self.index, sc.n_uavs)
        self.relaying = team.links != "full" or team.link_loss_probability > 0.0
        start = adjacency(team.links, sc.uav_initial_positions, team.comm_range)
        self.initial = initial_knowledge(sc, start)[self.index]
        self.truths: dict[int, np.ndarray] = {}
        self.odometry: dict[int, dict[int, np.ndarray]] = {0: {j: p for j, p in enumerate(sc.uav_initial_positions)}}
        self.intents: dict[tuple[int, int], dict[int, Intent]] = {}
        self.packets: dict[int, dict[int, list[Record]]] = {}
        self.relay: list[Record] = []
        self.gaps = Gaps(sc.n_uavs, team.history_steps)
        self.catch: list[Record] = []       # the step's catch-up records (``links``)
        self.step: tuple | None = None      # (k, round, hears, known, prediction) of the step under way
        self.malformed = 0
        self.last_positions: dict[int, np.ndarray] = {}
        self.silent: set[int] = set()       # peers not awaited since they timed out (until they are heard again)
        self.timeouts = 0
        self.waiting_since = time.monotonic()
        # realtime: a step's phases wait for the peers until deadline_fraction of the step has passed
        self.realtime = sc.mode == "realtime"
        self.budget = sc.deadline_fraction * sc.dt / sc.rate
        self.step_started = time.monotonic()
        self.missed = 0                     # peers' intents or packets not in by the step's deadline
        self.late_packets: list[Record] = []   # records of steps already closed: fused late at the next close
        self.skipped: dict[int, set] = {}      # step -> peers heard but not waited for (deadline, timeout)
        self.late_intents = 0
        self.behind_steps = 0               # realtime: steps flown holding the heading to catch up
        self.create_timer(0.1, self.progress, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # realtime: a one-shot continuation of progress once the executor has taken what came meanwhile
        self.more = self.create_timer(0.0005, self.go_on, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.more.cancel()
        self.rejoin = self.prepare_rejoin(declare_resume(self, sc.steps))
        self.diag_pub = endpoints.publisher(self, DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.odom_pub = endpoints.publisher(self, Odometry, topics.UAV_ODOM, qos.CONTROL)
        self.estimate_pub = endpoints.publisher(self, Odometry, topics.UAV_ESTIMATE, qos.CONTROL)
        self.peer_pub = endpoints.publisher(self, PointCloud2, topics.UAV_PEER, qos.CONTROL)
        self.intent_pub = endpoints.publisher(self, PointCloud2, topics.UAV_INTENT, qos.CONTROL)
        endpoints.subscription(self, Odometry, topics.TARGET_TRUTH, self.on_truth, qos.CONTROL, raw=True)
        for j in range(sc.n_uavs):
            if j != self.index:
                endpoints.subscription(self, PointCloud2, topics.uav_topic(j, topics.UAV_PEER),
                                       lambda data, j=j: self.on_packet(j, data), qos.CONTROL, raw=True)
                endpoints.subscription(self, PointCloud2, topics.uav_topic(j, topics.UAV_INTENT),
                                       lambda data, j=j: self.on_intent(j, data), qos.CONTROL, raw=True)
                endpoints.subscription(self, Odometry, topics.uav_topic(j, topics.UAV_ODOM),
                                       lambda data, j=j: self.on_odometry(j, data), qos.CONTROL, raw=True)
        self.get_logger().info(f"UAV {uav_id} of a decentralized team of {sc.n_uavs}: links {team.links}, "
                               f"{team.best_response_rounds} best-response rounds, controller {sc.controller}")

    def activate_node(self) -> None:
        if self.fusion.step == 0 and self.step is None and self.rejoin is None:
            self.publish_odometry(0)
            self.publish_estimate(0)
            self.publish_status(0, 0, 0)
        self.progress()

    def on_truth(self, data: bytes) -> None:
        try:
            state, k = conversions.truth_from_cdr(data, self.dt)
        except CdrError:
            self.malformed += 1
            return
        if k > self.fusion.step:
            self.truths[k] = state
            self.progress()

    def on_odometry(self, j: int, data: bytes) -> None:
        try:
            position, _heading, k = conversions.uav_state_from_cdr(data, self.dt)
        except CdrError:
            self.malformed += 1
            return
        self.odometry.setdefault(k, {})[j] = position
        self.last_positions[j] = position
        self.progress()

    def on_intent(self, j: int, data: bytes) -> None:
        try:
            intent = peers.intent_from_cdr(data)
        except CdrError:
            self.malformed += 1
            return
        self.silent.discard(j)
        if intent.sender == j and intent.step > self.fusion.step:
            self.intents.setdefault((intent.step, intent.round), {})[j] = intent
            self.progress()
        elif intent.sender == j:
            self.late_intents += 1          # its step is flown: too late to matter

    def on_packet(self, j: int, data: bytes) -> None:
        try:
            records, k = peers.records_from_cdr(data, self.dt)
        except CdrError:
            self.malformed += 1
            return
        self.silent.discard(j)
        if k > self.fusion.step:     # one writer's packets arrive in order: the n-th of a step is round n
            self.packets.setdefault(k, {}).setdefault(j, []).append(records)
            self.progress()
        elif j in self.skipped.get(k, ()):   # its step closed without it: fused late (re-filtering)
            self.late_packets += records
        elif k <= self.fusion.step - self.fusion.window:    # too old to be fused: dropped, counted
            self.fusion.counts.stale += len(records)

    def progress(self) -> None:
        """Take every phase of the step under way whose inputs are in."""
        closed = self.fusion.step
        try:
            while self.active and not self.done.done() and self.advance_phase():
                self.waiting_since = time.monotonic()
                if self.realtime and self.fusion.step > closed:
                    # one step per call: the messages that came meanwhile are taken before the next
                    self.more.reset()
                    break
        except RCLError:
            # SIGINT/SIGTERM shut the context down under a publish of a running team: the node is stopping
            if self.context.ok():
                raise

    def go_on(self) -> None:
        self.more.cancel()
        self.progress()

    def awaited(self, hears: list, arrived: dict) -> list | None:
        """The peers of ``hears`` to go on with: all of them once each has ``arrived``; without those that
        have kept the step waiting ``system.step_timeout`` seconds (now silent); None to wait on."""
        missing = [j for j in hears if j not in arrived]
        if not missing:
            return hears
        k = self.fusion.step + 1
        if self.realtime:                   # the step goes on at its deadline without them
            if time.monotonic() - self.step_started < self.budget:
                return None
            self.missed += len(missing)
            self.skipped.setdefault(k, set()).update(missing)
            return [j for j in hears if j not in missing]
        if time.monotonic() - self.waiting_since < self.scenario.step_timeout:
            return None
        self.silent.update(missing)
        self.skipped.setdefault(k, set()).update(missing)
        self.timeouts += 1
        self.get_logger().warn(f"step {self.fusion.step + 1}: nothing from UAV(s) "
                               f"{', '.join(str(j + 1) for j in missing)} for {self.scenario.step_timeout:g} s: "
                               f"going on without them")
        return [j for j in hears if j not in missing]

    def advance_phase(self) -> bool:
        """One phase of the protocol (the module docstring); False when it waits for a message."""
        if self.rejoin is not None:
            return self.rejoin_team()
        k = self.fusion.step + 1
        if self.step is None:
            return k <= self.scenario.steps and self.begin_step(k)
        _, r, hears, known, prediction = self.step
        rounds = self.scenario.team.best_response_rounds
        if r <= rounds and self.realtime and max(self.truths) > k:
            # behind the sim's clock (a newer truth is in): catch up, holding the heading, waiting for nobody
            self.behind_steps += 1
            self.step_started -= self.budget
            self.step = (k, rounds + 1, hears, known, prediction)
            self.fly_step(k, self.agent.heading)
            return True
        if r <= rounds:
            if r > 1:
                heard = self.intents.get((k, r - 1), {})
                hears = self.awaited(hears, heard)
                if hears is None:
                    return False
                known.update({j: heard[j] for j in hears})
            heading = respond(self.planner, *prediction, self.agent.position, self.agent.heading, known)
            self.step = (k, r + 1, hears, known, prediction)
            a = self.agent
            self.intent_pub.publish(peers.intent_cdr(Intent(self.index, k, r, float(a.position[0]),
                                                            float(a.position[1]), yaw_through_quaternion(heading)),
                                                     self.dt))
            if r == self.scenario.team.best_response_rounds:
                self.fly_step(k, heading)
            return True
        h = self.relay_round
        packets = self.packets.get(k, {})
        hears = self.awaited(hears, {j: p for j, p in packets.items() if len(p) >= h})
        if hears is None:
            return False
        self.step = (k, r, hears, known, prediction)
        received = [record for j in hears for record in packets[j][h - 1]]
        self.got += received
        fresh = fresh_records(self.fusion, k, received, self.seen) if self.relaying else []
        if h < self.scenario.team.relay_rounds:
            self.relay_round = h + 1
            self.peer_pub.publish(peers.records_cdr(self.index, fresh, k, self.dt))
        else:
            self.close_step(k, hears, fresh)
        return True

    def prepare_rejoin(self, resume) -> Rejoin | None:
        """A respawned member (``resume_*``, its last odometry after step R): it takes its place there
        and listens on /diagnostics for its peers' ``uavN: team`` statuses (transient-local: the newest are
        there at once), which carry their estimates with the full covariance."""
        if resume is None:
            return None
        step, x, y, heading = resume
        a = self.agent
        a.place(x, y, heading, step)
        rejoin = Rejoin(step, time.monotonic())
        rejoin.subscription = endpoints.subscription(self, DiagnosticArray, topics.DIAGNOSTICS,
                                                     lambda data: self.on_status(rejoin, data), qos.DIAGNOSTICS,
                                                     raw=True)
        return rejoin

    def on_status(self, rejoin: Rejoin, data: bytes) -> None:
        try:
            report = diagnostics.report_from_cdr(data)
        except CdrError:
            self.malformed += 1
            return
        for j in range(self.scenario.n_uavs):
            values = report.values.get(diagnostics.team_status_name(j))
            if j == self.index or values is None or "state_covariance" not in values:
                continue
            k = int(values["step"])
            if k >= rejoin.offers.get(j, (-1,))[0]:
                rejoin.offers[j] = (k, np.array([float(v) for v in values["state"].split(",")]),
                                    diagnostics.covariance_from_text(values["state_covariance"]))
        self.progress()

    def rejoin_team(self) -> bool:
        """Rejoin from the newest estimate of a peer it hears (``team.links`` at the peers' last odometry;
        any peer's once ``system.step_timeout`` has passed with none in reach): S, that estimate's step,
        is where it goes on. It flies the steps R+1..S it missed holding its heading (the failsafe of a
        UAV whose computer is down), draws and drops their measurement noise and link losses (its streams
        stay the fault-free run's), starts its filter from the peer's posterior (``Fusion.resume``) and
        publishes its odometry and estimate of S: the sim and its peers wait for it again."""
        rejoin, sc = self.rejoin, self.scenario
        everyone = np.array([self.last_positions.get(j, self.agent.position) if j != self.index
                             else self.agent.position for j in range(sc.n_uavs)], dtype=float)
        near = adjacency(sc.team.links, everyone, sc.team.comm_range)[self.index]
        offers = {j: o for j, o in rejoin.offers.items() if o[0] >= rejoin.after and
                  (near[j] or time.monotonic() - rejoin.since > sc.step_timeout)}
        if not offers:
            return False
        peer = max(offers, key=lambda j: (offers[j][0], -j))
        step, state, covariance = offers[peer]
        a = self.agent
        for _ in range(step - rejoin.after):
            a.fly(a.heading)
        a.skip_measurements(step)
        self.loss.skip(step)
        self.fusion.resume(step, state, covariance)
        self.truths = {k: v for k, v in self.truths.items() if k > step}
        self.odometry = {step: {**self.last_positions, self.index: a.position.copy()}}
        self.destroy_subscription(rejoin.subscription)
        self.rejoin = None
        self.get_logger().info(f"UAV {self.index + 1} rejoins the team after step {step} from UAV {peer + 1}'s "
                               f"estimate (last seen after step {rejoin.after}; {'a neighbour' if near[peer] else 'no neighbour in reach'})")
        self.publish_odometry(step)
        self.publish_estimate(step)
        self.publish_status(step, 0, 0)
        if step >= sc.steps:
            self.finish_node()
        return step < sc.steps

    def begin_step(self, k: int) -> bool:
        """Step k's links and round-1 knowledge, once its truth (and, with range links, every peer's
        odometry of step k - 1) is in."""
        team, n = self.scenario.team, self.scenario.n_uavs
        positions = self.odometry.get(k - 1, {})
        if k not in self.truths:
            return False
        if team.links == "range" and not self.realtime and self.awaited([j for j in range(n) if j != self.index and j not in self.silent],
                                                  positions) is None:
            return False
        kill_if_past(self, k)
        everyone = np.array([positions.get(j, self.last_positions.get(j, self.agent.position)) if j != self.index
                             else self.agent.position for j in range(n)], dtype=float)
        adjacent = isolate(adjacency(team.links, everyone, team.comm_range), team.isolated(k))[self.index]
        reachable = np.flatnonzero(adjacent & ~self.loss.lost()).tolist()
        hears = [j for j in reachable if j not in self.silent]
        if len(hears) < len(reachable):     # a silent peer's packet of this step, should it come, is fused late
            self.skipped.setdefault(k, set()).update(j for j in reachable if j in self.silent)
        if team.catch_up:
            heard = np.zeros(n, dtype=bool)
            heard[hears] = True
            self.catch = catch_up_records(self.fusion, k, self.gaps.resend_steps(heard))
        known = known_neighbours(self.fusion, k, self.initial)
        self.step = (k, 1, hears, known, self.fusion.predicted())
        self.step_started = time.monotonic()
        return True

    def fly_step(self, k: int, heading: float) -> None:
        a = self.agent
        a.fly(heading)
        tau, doppler = a.measure(self.truths.pop(k))
        self.own = Record(self.index, k, float(tau), float(doppler), float(a.position[0]), float(a.position[1]),
                          yaw_through_quaternion(a.heading))
        self.publish_odometry(k)
        self.peer_pub.publish(peers.records_cdr(self.index, [self.own] + self.relay + self.catch, k, self.dt))
        self.relay_round, self.got, self.seen = 1, [self.own], {self.own.key}

    def close_step(self, k: int, hears: list, fresh: list) -> None:
        # the packets of the step that came from peers it did not wait for (silent, or past the deadline)
        unawaited = [r for j in sorted(self.skipped.get(k, ())) for p in self.packets.get(k, {}).get(j, ()) for r in p]
        new = self.fusion.advance(k, self.got + self.late_packets + unawaited)
        self.late_packets = []
        self.skipped = {s: p for s, p in self.skipped.items() if s > k - self.fusion.window}
        self.relay = fresh
        self.step = None
        self.packets = {s: p for s, p in self.packets.items() if s > k}
        self.intents = {key: v for key, v in self.intents.items() if key[0] > k}
        self.odometry = {s: p for s, p in self.odometry.items() if s >= k - 1}
        self.publish_estimate(k)
        c = self.fusion.counts
        self.publish_status(k, len(hears), len(new))
        if k >= self.scenario.steps:
            self.get_logger().info(f"UAV {self.index + 1} finished: {k} steps, {c.fused} records fused "
                                   f"({c.late} late), {c.duplicates} duplicates, {c.stale} stale")
            self.finish_node()

    def publish_status(self, k: int, heard: int, fused: int) -> None:
        """The ``uavN: team`` status of step k: the estimate with its full covariance (the Odometry carries
        its blocks only), peers heard, records fused (this step, in all, late), duplicates, stale."""
        c = self.fusion.counts
        self.diag_pub.publish(diagnostics.diagnostics_cdr(k, self.dt, [diagnostics.status(
            diagnostics.team_status_name(self.index), diagnostics.OK, "fusing", {
                "step": k, "peers_heard": heard, "fused_this_step": fused, "fused": c.fused,
                "fused_late": c.late, "duplicates": c.duplicates, "stale": c.stale, "early": c.early,
                "malformed": self.malformed, "silent_peers": len(self.silent), "timeouts": self.timeouts,
                "missed": self.missed, "late_intents": self.late_intents, "behind_steps": self.behind_steps,
                "state": ",".join(repr(float(v)) for v in self.fusion.state),
                "state_covariance": diagnostics.covariance_text(self.fusion.covariance)},
            hardware_id=f"uav{self.index + 1}")]))

    def publish_odometry(self, k: int) -> None:
        a = self.agent
        self.odom_pub.publish(conversions.uav_odometry_cdr(self.index, a.position, a.heading, a.speed, k, self.dt))

    def publish_estimate(self, k: int) -> None:
        self.estimate_pub.publish(conversions.estimate_cdr(self.fusion.state, self.fusion.covariance, k, self.dt))


def main(args=None) -> int:
    return run_node(MemberNode, args)


if __name__ == "__main__":
    sys.exit(main())
