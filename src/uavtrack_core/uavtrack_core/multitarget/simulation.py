"""The offline run of many targets, and its yardstick.

Step k = 1..T, in the single-target simulation's order: the targets move; the base predicts its tracks
and chooses ``Psi_k``; each UAV flies with it (headings through quaternions, as in the ROS graph) and
lists its echoes; the base associates and updates. Beside the tracker runs a bank of EKFs told the true
association (target j's filter, started from the same prior, updated with exactly j's echoes, no gate):
the best any tracker can do on the same echoes. ``summary`` gives the run's figures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import ekf, gating
from ..agents import UavAgent
from ..angles import yaw_through_quaternion
from ..uav import heading_vector
from . import ospa
from .echoes import EchoSensor
from .scene import TargetsTruth
from .tracker import MultiTargetTracker, StepTracks, prior_estimate

#: the label metrics judge a target after its first this many steps
BURN_IN = 20


class KnownAssociationBank:
    """One EKF per target that is told which echoes are its own."""

    def __init__(self, scenario, seed: int):
        self.scenario, self.seed = scenario, seed
        self.variances = scenario.measurement_variances
        self.filters: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.step_index = 0
        self._start(0)

    def _start(self, step: int) -> None:
        for j in np.flatnonzero(self.scenario.targets.appear_step == step).tolist():
            self.filters[j] = prior_estimate(self.scenario, self.seed, j)

    def step(self, echoes, positions, velocities, alive) -> None:
        """Predict, then update each present target's filter with its own echoes (``Echoes.origins``)."""
        sc, n = self.scenario, positions.shape[0]
        self.step_index += 1
        for j, (x, p) in list(self.filters.items()):
            self.filters[j] = ekf.predict(x, p, sc.transition, sc.process_noise)
        self._start(self.step_index)
        for j in [j for j in self.filters if j not in set(alive.tolist())]:
            del self.filters[j]
        for j, (x, p) in self.filters.items():
            z = np.full(2 * n, np.nan)
            used = []
            for i, e in enumerate(echoes):
                mine = np.flatnonzero(e.origins == j)
                if mine.size:
                    z[i], z[n + i] = e.values[mine[0]]
                    used.append(i)
            result = ekf.update(x, p, z, positions, velocities, self.variances, np.array(used, dtype=int))
            self.filters[j] = (result.state, gating.guard_covariance(result.covariance)[0])

    def estimates(self, ids) -> np.ndarray:
        return np.array([self.filters[j][0] for j in np.asarray(ids).tolist()]).reshape(-1, 4)


@dataclass
class MultiRun:
    """Per-step record of a run of many targets; index 0 is the initial state."""

    controller: str
    seed: int
    dt: float
    truth_ids: list = field(default_factory=list)       # (n_k,) per step
    truth_states: list = field(default_factory=list)    # (n_k, 4)
    tracks: list = field(default_factory=list)          # StepTracks per step
    bank_states: list = field(default_factory=list)     # (n_k, 4): the known-association bank's, per truth
    uav_positions: list = field(default_factory=list)   # (N, 2)
    uav_headings: list = field(default_factory=list)    # (N,)
    echo_counts: list = field(default_factory=list)     # (N,)
    step_seconds: list = field(default_factory=list)    # the base's plan + update
    update_seconds: list = field(default_factory=list)  # association, updates and track management

    @property
    def steps(self) -> int:
        return len(self.truth_ids) - 1

    def confirmed_xy(self, k: int) -> np.ndarray:
        t = self.tracks[k]
        return t.states[t.confirmed, :2]


def simulate_multi(scenario, controller: str | None = None, seed: int | None = None,
                   steps: int | None = None) -> MultiRun:
    """Run ``scenario``'s targets for a seed and a team controller (the scenario's unless given)."""
    controller = scenario.controller if controller is None else controller
    seed = scenario.seed if seed is None else int(seed)
    steps = scenario.steps if steps is None else int(steps)
    n = scenario.n_uavs
    truth = TargetsTruth(scenario, seed)
    uavs = [UavAgent(scenario, i, seed) for i in range(n)]
    sensors = [EchoSensor(scenario, i, seed) for i in range(n)]
    tracker = MultiTargetTracker(scenario, controller, seed)
    bank = KnownAssociationBank(scenario, seed)
    run = MultiRun(controller, seed, scenario.dt)
    ids = truth.alive
    _record(run, ids, truth.states[ids], tracker.snapshot(), bank.estimates(ids), uavs, np.zeros(n, dtype=int),
            np.nan, np.nan)
    seen_positions = np.array([u.position for u in uavs])
    seen_headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
    for _ in range(steps):
        ids, states = truth.step()
        decision = tracker.plan(seen_positions, seen_headings)
        echoes = []
        for i, uav in enumerate(uavs):
            uav.fly(yaw_through_quaternion(decision.headings[i]))
            echoes.append(sensors[i].measure(uav.position, uav.velocity, ids, states))
        seen_positions = np.array([u.position for u in uavs])
        seen_headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
        started = time.perf_counter()
        tracks = tracker.update([e.values for e in echoes], seen_positions, seen_headings)
        update_seconds = time.perf_counter() - started
        bank.step(echoes, seen_positions, scenario.uav_speed * heading_vector(seen_headings), ids)
        _record(run, ids, states, tracks, bank.estimates(ids), uavs, np.array([len(e) for e in echoes]),
                tracker.plan_seconds + update_seconds, update_seconds)
    return run


def _record(run: MultiRun, ids, states, tracks: StepTracks, bank, uavs, counts, step_s, update_s) -> None:
    run.truth_ids.append(np.asarray(ids, dtype=int))
    run.truth_states.append(np.asarray(states, dtype=float).reshape(-1, 4))
    run.tracks.append(tracks)
    run.bank_states.append(bank)
    run.uav_positions.append(np.array([u.position for u in uavs]))
    run.uav_headings.append(np.array([u.heading for u in uavs]))
    run.echo_counts.append(counts)
    run.step_seconds.append(step_s)
    run.update_seconds.append(update_s)


def summary(run: MultiRun, scenario) -> dict:
    """The run's figures: GOSPA and OSPA (confirmed tracks, steps 1..T, time-averaged), the known-association
    bank's GOSPA and the ratio, the label metrics and the base's time per step."""
    c, p = scenario.targets.ospa_cutoff, scenario.targets.ospa_order
    truth_xy = [s[:, :2] for s in run.truth_states[1:]]
    track_xy = [run.confirmed_xy(k) for k in range(1, run.steps + 1)]
    gospa = ospa.gospa_series(truth_xy, track_xy, c, p)
    bank = ospa.gospa_series(truth_xy, [b[:, :2] for b in run.bank_states[1:]], c, p)
    labels = ospa.label_metrics(run.truth_ids, [s[:, :2] for s in run.truth_states],
                                [t.ids for t in run.tracks], [t.states[:, :2] for t in run.tracks],
                                [t.confirmed for t in run.tracks], c, burn_in=BURN_IN, order=p)
    gospa_mean, bank_mean = float(np.mean(gospa)), float(np.mean(bank))
    return {
        "controller": run.controller, "seed": run.seed, "steps": run.steps, "targets": scenario.n_targets,
        "gospa_mean": gospa_mean, "ospa_mean": float(np.mean(ospa.ospa_series(truth_xy, track_xy, c, p))),
        "gospa_known_association_mean": bank_mean,
        "gospa_over_known_association": gospa_mean / bank_mean if bank_mean > 0 else float("nan"),
        "targets_tracked_fraction": labels.worst_tracked_fraction,
        "tracked_fraction": {str(k): v for k, v in sorted(labels.tracked_fraction.items())},
        "false_tracks": labels.false_tracks, "track_swaps": labels.track_swaps,
        "update_ms_median": 1e3 * float(np.nanmedian(run.update_seconds[1:])),
        "step_ms_median": 1e3 * float(np.nanmedian(run.step_seconds[1:])),
    }
