"""Offline decentralized simulation: the team of a scenario for a seed, with no base station.

Step k = 1..T: the truth moves; the step's links are drawn (``links``: topology at the positions the
step starts from, each receiver's losses); every UAV predicts its own filter and the team runs
``team.best_response_rounds`` rounds of best responses (``planning``) on what each has heard; each
flies its heading (the UAV's own turn limit), measures, and broadcasts ``team.relay_rounds`` packets:
the first with its own record of step k and the records it first saw in the last round of step k - 1,
each later one with the records it first saw in the round before (relays: one hop per round; with
full links and no loss nothing needs relaying and nothing is), and a peer heard again after a gap the
records of the steps it missed (``links``: catch-up). Each UAV closes step k with its own
record and the packets it heard (``fusion.Fusion.advance``). The UAV nodes call the same objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..agents import TargetTruth, UavAgent
from ..angles import yaw_through_quaternion
from .fusion import RECORD_BYTES, Counts, Fusion, Record
from .links import Gaps, LinkLoss, adjacency, catch_up_records, heard, isolate
from .planning import INTENT_BYTES, Intent, Planner


@dataclass
class TeamRun:
    """Per-step record of a decentralized run; index 0 is the initial state."""

    controller: str
    links: str
    seed: int
    dt: float
    truth: np.ndarray         # (T+1, 4)
    estimates: np.ndarray     # (T+1, N, 4) each UAV's estimate when it closed the step
    covariances: np.ndarray   # (T+1, N, 4, 4)
    uav_positions: np.ndarray  # (T+1, N, 2)
    uav_headings: np.ndarray  # (T+1, N)
    heard: np.ndarray         # (T+1, N, N) bool, [k, i, j]: i heard j in step k
    fused: np.ndarray         # (T+1, N) records each UAV fused for the first time in the step
    records_sent: np.ndarray  # (T+1,) records broadcast (own and relayed)
    messages: np.ndarray      # (T+1,) messages broadcast (a packet per UAV and relay round, an intent per UAV and round)
    bytes: np.ndarray         # (T+1,) payload bytes broadcast (float64 fields; one copy per broadcast)
    settled: np.ndarray       # (T+1, N, 4) each UAV's estimate of step k after the W steps that may still
                              # bring its late records (NaN for the last W steps)
    counts: list = field(default_factory=list)  # per UAV, fusion.Counts at the end

    @property
    def steps(self) -> int:
        return self.truth.shape[0] - 1

    def position_errors(self) -> np.ndarray:
        """``||(x, y) - (x^_i, y^_i)||`` per step and UAV, (T+1, N)."""
        d = self.truth[:, None, :2] - self.estimates[..., :2]
        return np.hypot(d[..., 0], d[..., 1])


def _own_intent(uav, k: int, heading: float, round_index: int) -> Intent:
    return Intent(uav.index, k, round_index, float(uav.position[0]), float(uav.position[1]), heading)


def known_neighbours(fusion: Fusion, k: int, initial: dict) -> dict:
    """Round 0 of step k for one UAV: the position and heading after step k - 1 of every peer whose
    record of step k - 1 it holds (at k = 1: the scenario's formation, ``initial``)."""
    if k == 1:
        return dict(initial)
    return {j: Intent(j, k, 0, r.x, r.y, r.heading) for j, r in sorted(fusion.records.get(k - 1, {}).items())
            if j != fusion.index}


def plan_step(planner: Planner, fusions, uavs, hear: np.ndarray, k: int, rounds: int, initial) -> np.ndarray:
    """Every UAV's heading for step k after ``rounds`` best-response rounds; round r > 1 uses the intents
    of round r - 1 that reached each UAV over the step's links."""
    predictions = [f.predicted() for f in fusions]
    states = np.array([p[0] for p in predictions])
    covariances = np.array([p[1] for p in predictions])
    positions = np.array([u.position for u in uavs])
    held = np.array([u.heading for u in uavs])
    known = [known_neighbours(f, k, initial[i]) for i, f in enumerate(fusions)]
    headings = held
    for r in range(1, rounds + 1):
        folded = np.array([planner.folded_covariance(states[i], covariances[i], [known[i][j] for j in sorted(known[i])])
                           for i in range(len(uavs))])
        headings, _ = planner.best_responses(states, folded, positions, held)
        announced = [_own_intent(u, k, yaw_through_quaternion(float(headings[i])), r) for i, u in enumerate(uavs)]
        for i in range(len(uavs)):
            known[i].update({j: announced[j] for j in np.flatnonzero(hear[i]).tolist()})
    return headings


def initial_knowledge(scenario, adjacent: np.ndarray) -> list:
    """What each UAV knows of its peers at step 1: the formation of the scenario file."""
    p, h = scenario.uav_initial_positions, scenario.uav_initial_headings
    return [{j: Intent(j, 1, 0, float(p[j, 0]), float(p[j, 1]), float(h[j]))
             for j in np.flatnonzero(adjacent[i]).tolist()} for i in range(scenario.n_uavs)]


def _empty_run(scenario, seed: int, steps: int) -> TeamRun:
    n = scenario.n_uavs
    return TeamRun(
        controller=scenario.controller, links=scenario.team.links, seed=seed, dt=scenario.dt,
        truth=np.empty((steps + 1, 4)), estimates=np.empty((steps + 1, n, 4)),
        covariances=np.empty((steps + 1, n, 4, 4)), uav_positions=np.empty((steps + 1, n, 2)),
        uav_headings=np.empty((steps + 1, n)), heard=np.zeros((steps + 1, n, n), dtype=bool),
        fused=np.zeros((steps + 1, n), dtype=int), records_sent=np.zeros(steps + 1, dtype=int),
        messages=np.zeros(steps + 1, dtype=int), bytes=np.zeros(steps + 1, dtype=int),
        settled=np.full((steps + 1, n, 4), np.nan))


def fresh_records(fusion: Fusion, k: int, received, seen: set) -> list[Record]:
    """The records of ``received`` that UAV ``fusion`` sees for the first time in step k and will fuse
    (not held, not seen earlier in the step, not stale, not early): what it forwards next; ``seen`` grows."""
    out = []
    for r in received:
        if r.key not in seen and not fusion.holds(r.key) and k - fusion.window <= r.step <= k:
            seen.add(r.key)
            out.append(r)
    return out


def exchange(fusions, own: list, relay: list, hear: np.ndarray, k: int, relaying: bool, rounds: int = 1,
             catch: list | None = None):
    """Step k's ``team.relay_rounds`` packet rounds: round 1 carries each UAV's own record, its relays and
    its catch-up records (``catch``), round h > 1 the records it first saw in round h - 1; every UAV then
    closes the step with all it received.
    Returns the next step's relays (first seen in the last round), the records fused per UAV and the
    records broadcast."""
    n = len(fusions)
    got = [[own[i]] for i in range(n)]
    seen = [{own[i].key} for i in range(n)]
    outbox = [[own[i]] + relay[i] + (catch[i] if catch else []) for i in range(n)]
    sent = 0
    for _ in range(rounds):
        sent += sum(len(box) for box in outbox)
        fresh = []
        for i in range(n):
            received = [r for j in np.flatnonzero(hear[i]).tolist() for r in outbox[j]]
            got[i] += received
            fresh.append(fresh_records(fusions[i], k, received, seen[i]) if relaying else [])
        outbox = fresh
    fused = [len(fusion.advance(k, got[i])) for i, fusion in enumerate(fusions)]
    return outbox, fused, sent


def simulate_team(scenario, seed: int | None = None, steps: int | None = None) -> TeamRun:
    """Run the decentralized team of ``scenario`` (its seed and steps unless given)."""
    seed = scenario.seed if seed is None else int(seed)
    steps = scenario.steps if steps is None else int(steps)
    team, n = scenario.team, scenario.n_uavs
    truth = TargetTruth(scenario, seed)
    uavs = [UavAgent(scenario, i, seed) for i in range(n)]
    fusions = [Fusion(scenario, seed, i) for i in range(n)]
    losses = [LinkLoss(team.link_loss_probability, seed, i, n) for i in range(n)]
    planner = Planner(scenario)
    relaying = team.links != "full" or team.link_loss_probability > 0.0
    run = _empty_run(scenario, seed, steps)
    run.truth[0] = truth.state
    run.estimates[0] = [f.state for f in fusions]
    run.covariances[0] = [f.covariance for f in fusions]
    run.uav_positions[0] = [u.position for u in uavs]
    run.uav_headings[0] = [u.heading for u in uavs]
    initial = initial_knowledge(scenario, adjacency(team.links, run.uav_positions[0], team.comm_range))
    relay = [[] for _ in range(n)]
    gaps = [Gaps(n, team.history_steps) for _ in range(n)]
    for k in range(1, steps + 1):
        target = truth.step()
        adjacent = adjacency(team.links, np.array([u.position for u in uavs]), team.comm_range)
        hear = heard(isolate(adjacent, team.isolated(k)), losses)
        catch = [catch_up_records(fusions[i], k, gaps[i].resend_steps(hear[i])) for i in range(n)] \
            if team.catch_up else None
        headings = plan_step(planner, fusions, uavs, hear, k, team.best_response_rounds, initial)
        own = []
        for i, uav in enumerate(uavs):
            uav.fly(float(headings[i]))
            tau, doppler = uav.measure(target)
            own.append(Record(i, k, float(tau), float(doppler), float(uav.position[0]), float(uav.position[1]),
                              yaw_through_quaternion(uav.heading)))
        relay, fused, sent = exchange(fusions, own, relay, hear, k, relaying, team.relay_rounds, catch)
        run.truth[k] = target
        run.estimates[k] = [f.state for f in fusions]
        run.covariances[k] = [f.covariance for f in fusions]
        run.uav_positions[k] = [u.position for u in uavs]
        run.uav_headings[k] = [u.heading for u in uavs]
        run.heard[k], run.fused[k], run.records_sent[k] = hear, fused, sent
        if k >= team.history_steps:
            run.settled[k - team.history_steps] = [f.posteriors[k - team.history_steps][0] for f in fusions]
        run.messages[k] = n * team.relay_rounds + n * team.best_response_rounds
        run.bytes[k] = sent * RECORD_BYTES + n * team.best_response_rounds * INTENT_BYTES
    run.counts = [Counts(**vars(f.counts)) for f in fusions]
    return run
