"""Heading controllers, selected by name: none, osa, mem, osa-global, mem-global.

Every controller returns headings within the turn limit C of the previous ones.

* ``osa`` / ``mem``: the paper's search. A projected first-order gradient method
  in the offsets ``delta = Psi - Psi_prev`` over the box ``[-C, C]^N``, started at
  ``delta = 0`` (the previous headings): each iteration steps along ``-grad J``
  with step ``alpha_j = alpha_0 / 2^j`` (``alpha_0`` moves the steepest heading by
  2C), projects onto the box, and takes the first ``j`` with Armijo decrease
  ``J(new) <= J - 1e-4 grad.(delta - new)``. It stops when no step decreases J,
  the step falls below ``gradient.tolerance``, or after ``gradient.max_iterations``.
* ``osa-global`` / ``mem-global``: the best of a dense grid of
  ``global_search.grid_points`` offsets per UAV (a scrambled Sobol set of
  ``global_search.max_candidates`` points when the grid would be larger), then the
  same gradient search from it. It tells how far the local search falls short.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from .angles import wrap_angle
from .objectives import PROBLEMS, StepProblem

ARMIJO = 1e-4


@dataclass(frozen=True)
class Decision:
    """The headings chosen for one step and the objective there."""

    headings: np.ndarray
    cost: float          # osa: tr(P-_{k+1}) [m^2 + m^2/s^2]; mem: -log det S; none: nan
    evaluations: int     # candidate heading sets evaluated


@dataclass(frozen=True)
class SearchSettings:
    turn_limit: float
    max_iterations: int = 20
    max_backtracks: int = 8
    tolerance: float = 1e-6
    grid_points: int = 41
    max_candidates: int = 20000


def projected_gradient(problem: StepProblem, previous: np.ndarray, start: np.ndarray,
                       settings: SearchSettings) -> tuple[np.ndarray, float, int]:
    """Minimise ``problem`` over offsets in ``[-C, C]^N`` from ``start``; returns (offsets, cost, evaluations)."""
    c = settings.turn_limit
    delta = np.clip(start, -c, c)
    cost, grad = problem.cost_and_gradient(previous + delta)
    evaluations = 1
    ladder = 0.5 ** np.arange(settings.max_backtracks + 1)
    for _ in range(settings.max_iterations):
        steepest = np.max(np.abs(grad))
        if not np.isfinite(steepest) or steepest == 0.0:
            break
        trials = np.clip(delta - np.outer(ladder * (2.0 * c / steepest), grad), -c, c)
        costs = problem.cost(previous + trials)
        evaluations += len(trials)
        decrease = (delta - trials) @ grad
        accepted = np.flatnonzero((costs <= cost - ARMIJO * decrease) & (decrease > 0))
        if accepted.size == 0:
            break
        new = trials[accepted[0]]
        step = np.max(np.abs(new - delta))
        delta = new
        if step < settings.tolerance:
            cost = float(costs[accepted[0]])
            break
        cost, grad = problem.cost_and_gradient(previous + delta)
        evaluations += 1
    return delta, float(cost), evaluations


def candidate_offsets(n_uavs: int, settings: SearchSettings) -> np.ndarray:
    """Offsets for the global search: the full grid, or a Sobol set if the grid is too large."""
    c = settings.turn_limit
    g = settings.grid_points
    if g ** n_uavs <= settings.max_candidates:
        axis = np.linspace(-c, c, g)
        return np.stack(np.meshgrid(*([axis] * n_uavs), indexing="ij"), axis=-1).reshape(-1, n_uavs)
    sobol = qmc.Sobol(d=n_uavs, scramble=True, seed=0)
    points = sobol.random(settings.max_candidates)
    return np.vstack([np.zeros(n_uavs), (2.0 * points - 1.0) * c])


class Controller:
    """Chooses the next headings from ``(x-_k, P-_k)`` and the receivers' previous states."""

    def __init__(self, name: str, settings: SearchSettings, speed: float, dt: float,
                 measurement_variances: np.ndarray, transition: np.ndarray, process_noise: np.ndarray):
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLER_NAMES)}")
        self.name = name
        self.objective = None if name == "none" else name.split("-")[0]
        self.is_global = name.endswith("-global")
        self.settings = settings
        self.model = (speed, dt, np.asarray(measurement_variances, dtype=float), transition, process_noise)
        self._offsets = {}

    def problem(self, state_pred, cov_pred, prev_positions, objective=None) -> StepProblem:
        """The step's optimisation problem (``objective`` defaults to this controller's)."""
        kind = objective or self.objective
        return PROBLEMS[kind](state_pred, cov_pred, prev_positions, *self.model)

    def choose(self, state_pred, cov_pred, prev_positions, prev_headings) -> Decision:
        prev_headings = np.asarray(prev_headings, dtype=float)
        if self.objective is None:
            return Decision(prev_headings.copy(), float("nan"), 0)
        problem = self.problem(state_pred, cov_pred, prev_positions)
        start = np.zeros_like(prev_headings)
        evaluations = 0
        if self.is_global:
            n = prev_headings.size
            if n not in self._offsets:
                self._offsets[n] = candidate_offsets(n, self.settings)
            offsets = self._offsets[n]
            costs = problem.cost(prev_headings + offsets)
            evaluations += len(offsets)
            start = offsets[int(np.argmin(costs))]
        delta, cost, used = projected_gradient(problem, prev_headings, start, self.settings)
        headings = wrap_angle(prev_headings + delta)
        return Decision(headings, cost, evaluations + used)


CONTROLLER_NAMES = ("none", "osa", "mem", "osa-global", "mem-global")


def make_controller(name: str, scenario) -> Controller:
    """The controller ``name`` configured from a Scenario."""
    settings = SearchSettings(
        turn_limit=scenario.turn_limit,
        max_iterations=scenario.gradient_max_iterations,
        max_backtracks=scenario.gradient_max_backtracks,
        tolerance=scenario.gradient_tolerance,
        grid_points=scenario.global_grid_points,
        max_candidates=scenario.global_max_candidates,
    )
    return Controller(name, settings, scenario.uav_speed, scenario.dt, scenario.measurement_variances,
                      scenario.transition, scenario.process_noise)
