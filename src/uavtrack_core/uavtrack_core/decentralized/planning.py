"""A UAV's heading for the step: its best response to the headings its neighbours announced.

With the others' headings fixed, the team's objective in UAV i's heading is a one-UAV objective at a
folded covariance. The others O add information ``sum_{j in O} H_j^T R_j^-1 H_j`` (their H at the
positions their headings lead to, at i's own ``x-``), so with

    P' = ((P-)^-1 + sum_{j in O} H_j^T R_j^-1 H_j)^-1

OSA's ``tr(A (P^-1 + H^T R^-1 H)^-1 A^T + Q)`` over the team is OSA's for UAV i alone at P', and
MEM's ``log det(H P- H^T + R)`` is ``log det S_O + log det(H_i P' H_i^T + R_i)`` (a Schur
complement), MEM's for UAV i alone at P' plus a constant. The one-UAV problem is the controller's
own search (``controllers.Controller``: the paper's projected gradient within the turn limit).
Rounds: round 1 takes each neighbour's last record (its position and heading after the previous
step: holding heading), round r > 1 the intents the neighbours announced in round r - 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import bistatic
from ..controller_registry import make_controller
from ..uav import fly, limit_headings

#: An intent on the wire: sender, step, round, x, y, heading, each a float64
INTENT_FIELDS = ("sender", "step", "round", "x", "y", "heading")
INTENT_BYTES = 8 * len(INTENT_FIELDS)


@dataclass(frozen=True)
class Intent:
    """UAV ``sender``'s heading for ``step`` after best-response round ``round`` (0: the heading it held),
    from ``(x, y)``, where it was when the step began."""

    sender: int
    step: int
    round: int
    x: float
    y: float
    heading: float


class Planner:
    """The best responses of a controller (none, osa, mem) for one or several UAVs at once."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.controller = make_controller(scenario.controller, scenario).implementation
        self.pair_variances = np.array([scenario.delay_variance, scenario.doppler_variance])
        self.speed, self.dt, self.turn_limit = scenario.uav_speed, scenario.dt, scenario.turn_limit

    def folded_covariance(self, state_pred, cov_pred, others) -> np.ndarray:
        """P' of the module docstring for the ``others`` (intents) at the prediction."""
        if not others:
            return np.asarray(cov_pred, dtype=float)
        start = np.array([[o.x, o.y] for o in others])
        positions, velocities = fly(start, np.array([o.heading for o in others]), self.speed, self.dt)
        _, big_h = bistatic.measure_and_jacobian(state_pred, positions, velocities)
        m = len(others)
        r_inv = np.concatenate([np.full(m, 1.0 / self.pair_variances[0]), np.full(m, 1.0 / self.pair_variances[1])])
        information = np.linalg.inv(cov_pred) + big_h.T @ (big_h * r_inv[:, None])
        folded = np.linalg.inv(information)
        return 0.5 * (folded + folded.T)

    def best_responses(self, states_pred, folded, positions, headings) -> tuple[np.ndarray, np.ndarray]:
        """Headings (S,) and objective values (S,) of S UAVs, each at its own ``x-`` (S, 4) and P' (S, 4, 4),
        from its position (S, 2) and heading (S,); within the turn limit."""
        headings = np.asarray(headings, dtype=float)
        if self.controller.objective is None:
            return headings.copy(), np.full(headings.size, np.nan)
        decision = self.controller.choose_many(np.asarray(states_pred, dtype=float), np.asarray(folded, dtype=float),
                                               np.asarray(positions, dtype=float)[:, None, :], headings[:, None],
                                               self.pair_variances)
        flown, _ = limit_headings(headings, np.asarray(decision.headings, dtype=float)[:, 0], self.turn_limit)
        return flown, np.asarray(decision.cost, dtype=float)


def respond(planner: Planner, state_pred, cov_pred, position, held: float, known: dict) -> float:
    """One UAV's best response (a UAV node's round): ``Planner.best_responses`` of one, given the
    intents ``known`` (sender -> Intent) of the peers it heard; the offline team stacks every UAV's."""
    folded = planner.folded_covariance(state_pred, cov_pred, [known[j] for j in sorted(known)])
    headings, _ = planner.best_responses(np.asarray(state_pred, dtype=float)[None], folded[None],
                                         np.asarray(position, dtype=float)[None], np.array([float(held)]))
    return float(headings[0])
