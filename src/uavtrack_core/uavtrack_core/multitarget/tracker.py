"""The base station's tracker of many targets: per-track EKFs, association, track management, the team plan.

Per step k: ``plan`` predicts every track (``ekf.predict``) and asks the team controller for ``Psi_k``;
``update`` associates the UAVs' echoes with the tracks (``tracker.association``: joint GNN or JPDA), updates
each track, keeps the table (M of N, deletion, duplicates; a step is a track's hit when its echoes' log-likelihood
ratio against clutter is positive: in dense clutter a track that only catches false echoes misses) and, with ``tracker.initiation: echoes``, starts
tracks from the echoes no track claimed. With ``prior``, target j's track starts at ``x0_j + L n`` (stream
INITIAL_ESTIMATE, index j), confirmed, at the target's appear step. One track, every echo detected, no
clutter: the update is ``agents.Tracker``'s (the per-UAV gate, one batch EKF update), number for number.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import ekf, gating, random_streams
from ..controller_api import Decision
from ..uav import heading_vector
from . import association, initiation
from .team import TeamController
from .tracks import TrackTable


def prior_estimate(scenario, seed: int, target: int) -> tuple[np.ndarray, np.ndarray]:
    """``x0_j + L n``, ``L L^T = P0``, n from stream (INITIAL_ESTIMATE, j); and ``P0``."""
    rng = random_streams.stream(seed, random_streams.INITIAL_ESTIMATE, target)
    p0 = scenario.initial_covariance
    return scenario.targets.initial_states[target] + np.linalg.cholesky(p0) @ rng.standard_normal(4), p0


#: the log-likelihood ratio a step must reach to be a tentative track's hit (a confirmed one's: 0): odds of
#: 1000 to 1 that the echoes are the track's rather than clutter, so a candidate born of false echoes in dense
#: clutter is not confirmed by the false echoes its wide gate keeps catching
TENTATIVE_EVIDENCE = float(np.log(1000.0))


@dataclass(frozen=True)
class StepTracks:
    """The tracks after a step: ids (T,), states (T, 4), covariances (T, 4, 4), confirmed (T,)."""

    ids: np.ndarray
    states: np.ndarray
    covariances: np.ndarray
    confirmed: np.ndarray
    deleted: tuple = ()
    born: tuple = ()


@dataclass
class _BirthSettings:
    birth_uavs: int
    gate: float
    max_speed: float


class MultiTargetTracker:
    """The tracks of a run and the team controller that flies for them."""

    def __init__(self, scenario, controller: str, seed: int):
        self.scenario = scenario
        t = scenario.targets
        self.settings = t
        self.controller = TeamController(controller, scenario)
        self.speed = scenario.uav_speed
        self.variances = scenario.measurement_variances
        self.gate = gating.gate_threshold(t.gate_probability)
        self.association = association.Settings(self.gate, t.detection_probability, t.clutter_density,
                                                self.variances)
        self.birth = _BirthSettings(t.birth_uavs, self.gate, scenario.max_target_speed)
        self.seed = seed
        self.table = TrackTable(t)
        self.step_index = 0
        self.predicted = False
        self.plan_seconds = 0.0
        self.covariance_repairs = 0
        self.last_decision: Decision | None = None
        if t.initiation == "prior":
            self._start_priors(0)

    def _start_priors(self, step: int) -> None:
        if self.settings.initiation != "prior":
            return
        for j in np.flatnonzero(self.settings.appear_step == step).tolist():
            self.table.add(*prior_estimate(self.scenario, self.seed, j), True, step)

    @property
    def tracks(self):
        return self.table.tracks

    def plan(self, prev_positions, prev_headings, active=None) -> Decision:
        """Predict every track to step k+1 and choose the team's headings."""
        started = time.perf_counter()
        for track in self.tracks:
            track.state, track.covariance = ekf.predict(track.state, track.covariance, self.scenario.transition,
                                                        self.scenario.process_noise)
        self._start_priors(self.step_index + 1)
        self.predicted = True
        tracks = self.tracks
        states = np.array([t.state for t in tracks]).reshape(-1, 4)
        covs = np.array([t.covariance for t in tracks]).reshape(-1, 4, 4)
        self.last_decision = self.controller.choose(states, covs, self.table.weights(self.settings.tentative_weight),
                                                    np.asarray(prev_positions, dtype=float),
                                                    np.asarray(prev_headings, dtype=float), active,
                                                    index=self.step_index + 1)
        self.plan_seconds = time.perf_counter() - started
        return self.last_decision

    def update(self, echoes, positions, headings, reported=None) -> StepTracks:
        """Step k+1's update with each UAV's echoes (list of (E_i, 2)) and the receivers' states then.
        ``reported``: the UAVs that reported the step (default: all); a step no UAV reported is neither a
        hit nor a miss of any track."""
        if not self.predicted:
            raise RuntimeError("update() before plan(): the step has no prediction")
        positions = np.asarray(positions, dtype=float)
        velocities = self.speed * heading_vector(np.asarray(headings, dtype=float))
        echoes = [np.asarray(z, dtype=float).reshape(-1, 2) for z in echoes]
        tracks = self.tracks
        states = np.array([t.state for t in tracks]).reshape(-1, 4)
        covs = np.array([t.covariance for t in tracks]).reshape(-1, 4, 4)
        if self.settings.association == "jpda":
            new_states, new_covs, evidence, gated = association.jpda(states, covs, echoes, positions, velocities,
                                                                     self.association)
        else:
            assigned, gated, evidence = association.gnn(states, covs, echoes, positions, velocities, self.association)
            new_states, new_covs = self._batch_updates(states, covs, assigned, echoes, positions, velocities)
        hits = evidence > np.array([0.0 if t.confirmed else TENTATIVE_EVIDENCE for t in tracks]).reshape(-1)
        for track, state, cov, hit in zip(tracks, new_states, new_covs, hits):
            cov, repaired = gating.guard_covariance(cov)
            self.covariance_repairs += int(repaired)
            track.state, track.covariance = state, cov
            if reported is None or len(reported) > 0:
                self.table.record(track, hit)
        self.step_index += 1
        born = self._births(echoes, gated, positions, velocities)
        deleted = self.table.prune()
        self.predicted = False
        return self.snapshot(deleted, born)

    def _batch_updates(self, states, covs, assigned, echoes, positions, velocities):
        """One EKF update per track at its prediction with the echoes assigned to it."""
        n = positions.shape[0]
        out_states, out_covs = [], []
        for t in range(states.shape[0]):
            used = np.flatnonzero(assigned[t] >= 0)
            z = np.full(2 * n, np.nan)
            for i in used.tolist():
                z[i], z[n + i] = echoes[i][assigned[t, i]]
            result = ekf.update(states[t], covs[t], z, positions, velocities, self.variances,
                                None if used.size == n else used)
            out_states.append(result.state)
            out_covs.append(result.covariance)
        return out_states, out_covs

    def _births(self, echoes, gated, positions, velocities) -> tuple:
        if self.settings.initiation != "echoes":
            return ()
        free = [~g.any(axis=0) if g.size else np.ones(len(z), dtype=bool) for g, z in zip(gated, echoes)]
        states, covs, _ = initiation.births(echoes, free, positions, velocities, self.variances, self.birth,
                                            self.step_index)
        born = []
        for state, cov in zip(states, covs):
            track = self.table.add(state, cov, False, self.step_index)
            self.table.record(track, True)
            born.append(track.id)
        return tuple(born)

    def snapshot(self, deleted=(), born=()) -> StepTracks:
        tracks = self.tracks
        return StepTracks(np.array([t.id for t in tracks], dtype=int),
                          np.array([t.state for t in tracks]).reshape(-1, 4),
                          np.array([t.covariance for t in tracks]).reshape(-1, 4, 4),
                          np.array([t.confirmed for t in tracks], dtype=bool), tuple(deleted), tuple(born))
