"""The team controller: the UAVs' headings for every track at once, under the turn limit.

``osa`` and ``mem`` of many tracks minimise the weighted sum of each track's one-step cost,
``J(Psi) = sum_t w_t J_t(Psi)`` (``w = 1`` for a confirmed track, ``tracker.tentative_weight`` for a tentative
one), with ``dJ/dpsi_i = sum_t w_t dJ_t/dpsi_i`` from each track's analytic gradient (``objectives``), by the
same projected-gradient search as one target (``controllers.projected_gradient``). A team of one confirmed
track is the paper's problem and is solved by the paper's controller itself (the same numbers).
``nearest`` is the baseline that splits the team: each UAV is given to the confirmed track nearest to it
(every track if none is confirmed), and each track's UAVs fly the paper's OSA for that track alone.
``none`` holds every heading.
"""

from __future__ import annotations

import numpy as np

from ..angles import wrap_angle
from ..controller_api import Decision
from ..controller_registry import TEAM_CONTROLLERS, make_controller
from ..controllers import projected_gradient


class _TeamEvaluation:
    def __init__(self, evaluation, weights):
        self.evaluation, self.weights = evaluation, weights
        self.cost = (weights[:, None] * evaluation.cost).sum(axis=0, keepdims=True)       # (1, L)

    def gradient(self, pick=None):
        if pick is None:
            return (self.weights[:, None, None] * self.evaluation.gradient()).sum(axis=0, keepdims=True)
        picks = np.full(self.weights.size, int(np.asarray(pick).ravel()[0]))
        return (self.weights[:, None] * self.evaluation.gradient(picks)).sum(axis=0, keepdims=True)


class TeamProblem:
    """``sum_t w_t J_t`` of a stack of T per-track problems as one problem (the projected gradient's view)."""

    def __init__(self, problem, weights):
        self.problem, self.weights = problem, np.asarray(weights, dtype=float)

    def evaluate(self, headings) -> _TeamEvaluation:
        headings = np.asarray(headings, dtype=float)                                     # (1, L, N)
        return _TeamEvaluation(self.problem.evaluate(np.broadcast_to(headings, (self.weights.size,)
                                                                     + headings.shape[1:])), self.weights)

    def cost_and_gradient(self, headings) -> tuple[float, np.ndarray]:
        """The team cost and its gradient (N,) at one heading set (N,)."""
        evaluation = self.evaluate(np.asarray(headings, dtype=float)[None, None])
        return float(evaluation.cost[0, 0]), evaluation.gradient()[0, 0]

    def subset(self, keep):
        return self      # one problem: the search stops once it is dropped


class TeamController:
    """The base's controller of a run with many targets (``TEAM_CONTROLLERS``)."""

    def __init__(self, name: str, scenario):
        if name not in TEAM_CONTROLLERS:
            raise ValueError(f"unknown team controller {name!r}: one of {', '.join(TEAM_CONTROLLERS)}")
        self.name = name
        self.single = make_controller("osa" if name == "nearest" else name, scenario)
        self.speed, self.dt = scenario.uav_speed, scenario.dt
        self.variances = np.asarray(scenario.measurement_variances, dtype=float)

    def choose(self, states, covariances, weights, prev_positions, prev_headings, active=None,
               index: int | None = None) -> Decision:
        """Headings (N,) for the predicted tracks ``states`` (T, 4), ``covariances`` (T, 4, 4), ``weights`` (T,)."""
        prev = np.asarray(prev_headings, dtype=float)
        weights = np.asarray(weights, dtype=float)
        positions = np.asarray(prev_positions, dtype=float)
        live = np.flatnonzero(weights > 0.0)
        if self.name == "none" or live.size == 0:
            return Decision(prev.copy(), float("nan"), 0)
        if self.name == "nearest":
            return self._nearest(states, covariances, weights, positions, prev, active, index)
        if live.size == 1 and weights[live[0]] == 1.0:
            return self.single.choose(states[live[0]], covariances[live[0]], positions, prev, active, index=index)
        return self._team(np.asarray(states)[live], np.asarray(covariances)[live], weights[live], positions, prev,
                          active)

    def _team(self, states, covariances, weights, positions, prev, active) -> Decision:
        n = prev.size
        uavs = np.arange(n) if active is None else np.asarray(active, dtype=int)
        headings = prev.copy()
        if uavs.size == 0:
            return Decision(headings, float("nan"), 0)
        variances = np.concatenate([self.variances[:n][uavs], self.variances[n:][uavs]])
        count = states.shape[0]
        inner = self.single.implementation
        problem = inner.problem(states, covariances, np.broadcast_to(positions[uavs], (count, uavs.size, 2)),
                                variances=variances)
        delta, cost, evaluations = projected_gradient(TeamProblem(problem, weights), prev[uavs][None],
                                                      np.zeros((1, uavs.size)), inner.settings)
        headings[uavs] = wrap_angle(prev[uavs] + delta[0])
        return Decision(headings, float(cost[0]), int(evaluations[0]))

    def _nearest(self, states, covariances, weights, positions, prev, active, index) -> Decision:
        states = np.asarray(states, dtype=float)
        candidates = np.flatnonzero(weights >= 1.0)
        if candidates.size == 0:
            candidates = np.flatnonzero(weights > 0.0)
        uavs = np.arange(prev.size) if active is None else np.asarray(active, dtype=int)
        distance = np.linalg.norm(positions[uavs][:, None, :] - states[candidates, :2][None], axis=-1)
        owner = candidates[np.argmin(distance, axis=1)]
        headings, total, evaluations = prev.copy(), 0.0, 0
        for t in np.unique(owner).tolist():
            group = uavs[owner == t]
            part = self.single.choose(states[t], covariances[t], positions, prev, group, index=index)
            headings[group] = part.headings[group]
            total += part.cost if np.isfinite(part.cost) else 0.0
            evaluations += part.evaluations
        return Decision(headings, total, evaluations)
