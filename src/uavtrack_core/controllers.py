"""The built-in heading controllers none, osa, mem, osa-global, mem-global, and selection by name.

Each implements the interface of ``controller_api`` (``plan(step)``) and returns headings within
the turn limit C of the previous ones. ``make_controller(name, scenario)`` resolves a built-in
name, ``package.module:Class``, or the name of an entry point in group ``uavtrack.controllers``
(``controller_registry``), and wraps the controller in ``GuardedController``.

* ``osa`` / ``mem``: the paper's search. A projected first-order gradient method
  in the offsets ``delta = Psi - Psi_prev`` over the box ``[-C, C]^N``, started at
  ``delta = 0`` (the previous headings): each iteration steps along ``-grad J``
  with step ``alpha_j = alpha_0 / 2^j`` (``alpha_0`` moves the steepest heading by
  2C), projects onto the box, and takes the first ``j`` with Armijo decrease
  ``J(new) <= J - 1e-4 grad.(delta - new)``. It stops when no step decreases J,
  the step falls below ``gradient.tolerance``, or after ``gradient.max_iterations``.
* ``osa-global`` / ``mem-global``: the best of a dense grid of
  ``global_search.grid_points`` offsets per UAV (a scrambled Sobol set of the largest power of two within
  ``global_search.max_candidates`` points when the grid would be larger), then the
  same gradient search from it. It tells how far the local search falls short.
  The full grid's costs come from per-UAV terms of the information matrix
  (``StepProblem.grid_costs``), which is exact and makes the grid cheap.
  Default 21 points (3 degrees apart at C = 30 degrees): see paper_scenario.yaml for
  the measured trade against 41 and 81 points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .angles import wrap_angle
from .controller_api import ControlModel, ControlStep, Decision, GuardedController, HeadingController, model_of
from .objectives import PROBLEMS, StepProblem

ARMIJO = 1e-4


@dataclass(frozen=True)
class SearchSettings:
    turn_limit: float
    max_iterations: int = 20
    max_backtracks: int = 8
    tolerance: float = 1e-6
    grid_points: int = 21
    max_candidates: int = 20000


def projected_gradient(problem: StepProblem, previous: np.ndarray, start: np.ndarray,
                       settings: SearchSettings) -> tuple[np.ndarray, float, int]:
    """Minimise ``problem`` over offsets in ``[-C, C]^N`` from ``start``; returns (offsets, cost, evaluations).

    The backtracking ladder is tried in order and stops at the first accepted step,
    which is the step the batch form "first j with Armijo decrease" selects. The
    loop works on Python floats (N is small; numpy calls cost about a microsecond each).
    """
    c = float(settings.turn_limit)
    prev = [float(p) for p in np.asarray(previous, dtype=float)]
    delta = [min(c, max(-c, float(d))) for d in np.asarray(start, dtype=float)]
    cost, grad_arr = problem.cost_and_gradient(np.add(prev, delta))
    grad = grad_arr.tolist()
    evaluations = 1
    scale0 = 2.0 * c
    ladder = [0.5 ** j for j in range(settings.max_backtracks + 1)]
    for _ in range(settings.max_iterations):
        steepest = max(abs(g) for g in grad)
        if not math.isfinite(steepest) or steepest == 0.0:
            break
        direction = [g * (scale0 / steepest) for g in grad]
        new = None
        for factor in ladder:
            trial = [min(c, max(-c, d - factor * u)) for d, u in zip(delta, direction)]
            decrease = sum((d - t) * g for d, t, g in zip(delta, trial, grad))
            if not decrease > 0.0:
                continue
            trial_cost = problem.cost_one([p + t for p, t in zip(prev, trial)])
            evaluations += 1
            if trial_cost <= cost - ARMIJO * decrease:
                new = trial
                break
        if new is None:
            break
        step = max(abs(t - d) for t, d in zip(new, delta))
        delta = new
        if step < settings.tolerance:
            cost = trial_cost
            break
        cost, grad_arr = problem.cost_and_gradient(np.add(prev, delta))
        grad = grad_arr.tolist()
        evaluations += 1
    return np.array(delta), float(cost), evaluations


def uses_full_grid(n_uavs: int, settings: SearchSettings) -> bool:
    """Whether the global search evaluates the full grid (else a Sobol set)."""
    return settings.grid_points ** n_uavs <= settings.max_candidates


def candidate_offsets(n_uavs: int, settings: SearchSettings) -> np.ndarray:
    """Offsets for the global search: the full grid (``meshgrid`` "ij" order), or a Sobol set if the grid is too large."""
    c = settings.turn_limit
    g = settings.grid_points
    if uses_full_grid(n_uavs, settings):
        axis = np.linspace(-c, c, g)
        return np.stack(np.meshgrid(*([axis] * n_uavs), indexing="ij"), axis=-1).reshape(-1, n_uavs)
    from scipy.stats import qmc   # imported only when needed: scipy.stats takes ~0.3 s to import

    sobol = qmc.Sobol(d=n_uavs, scramble=True, seed=0)
    # the largest power of two within the budget keeps the Sobol set balanced
    points = sobol.random_base2(max(1, int(np.floor(np.log2(settings.max_candidates)))))
    return np.vstack([np.zeros(n_uavs), (2.0 * points - 1.0) * c])


def search_settings(scenario) -> SearchSettings:
    """The gradient and global search settings of a Scenario."""
    return SearchSettings(
        turn_limit=scenario.turn_limit,
        max_iterations=scenario.gradient_max_iterations,
        max_backtracks=scenario.gradient_max_backtracks,
        tolerance=scenario.gradient_tolerance,
        grid_points=scenario.global_grid_points,
        max_candidates=scenario.global_max_candidates,
    )


class Controller(HeadingController):
    """none / osa / mem / osa-global / mem-global: the next headings from ``(x-_k, P-_k)`` and the receivers' previous states."""

    def __init__(self, model: ControlModel, name: str = "osa", settings: SearchSettings | None = None):
        if name not in CONTROLLER_NAMES:
            raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLER_NAMES)}")
        super().__init__(model)
        self.name = name
        self.objective = None if name == "none" else name.split("-")[0]
        self.is_global = name.endswith("-global")
        self.settings = search_settings(model.scenario) if settings is None else settings
        self.problem_model = (model.speed, model.dt, np.asarray(model.measurement_variances, dtype=float),
                              model.transition, model.process_noise)
        self._offsets = {}

    def plan(self, step: ControlStep) -> Decision:
        active = step.active if step.active.size < step.headings.size else None
        return self.choose(step.state, step.covariance, step.positions, step.headings, active)

    def problem(self, state_pred, cov_pred, prev_positions, objective=None, variances=None) -> StepProblem:
        """The step's optimisation problem (``objective`` defaults to this controller's; ``variances``,
        ordered ``[tau_1..tau_M, f_1..f_M]``, to the model's for all N UAVs)."""
        kind = objective or self.objective
        speed, dt, model_variances, transition, process_noise = self.problem_model
        return PROBLEMS[kind](state_pred, cov_pred, prev_positions, speed, dt,
                              model_variances if variances is None else variances, transition, process_noise)

    def choose(self, state_pred, cov_pred, prev_positions, prev_headings, active=None) -> Decision:
        """Headings for every UAV. With ``active`` (indices), only those UAVs are planned for: the
        objective counts their measurements alone (a lost UAV adds none) and the others hold heading."""
        prev_headings = np.asarray(prev_headings, dtype=float)
        n_all = prev_headings.size
        if active is not None and len(active) < n_all:
            active = np.asarray(active, dtype=int)
            headings = prev_headings.copy()
            if self.objective is None or active.size == 0:
                return Decision(headings, float("nan"), 0)
            variances = self.problem_model[2]
            sub = self._choose(state_pred, cov_pred, np.asarray(prev_positions, dtype=float)[active],
                               prev_headings[active], np.concatenate([variances[:n_all][active],
                                                                      variances[n_all:][active]]))
            headings[active] = sub.headings
            return Decision(headings, sub.cost, sub.evaluations)
        return self._choose(state_pred, cov_pred, prev_positions, prev_headings)

    def _choose(self, state_pred, cov_pred, prev_positions, prev_headings, variances=None) -> Decision:
        if self.objective is None:
            return Decision(prev_headings.copy(), float("nan"), 0)
        problem = self.problem(state_pred, cov_pred, prev_positions, variances=variances)
        start = np.zeros_like(prev_headings)
        evaluations = 0
        if self.is_global:
            n = prev_headings.size
            if n not in self._offsets:
                c = self.settings.turn_limit
                self._offsets[n] = (candidate_offsets(n, self.settings), np.linspace(-c, c, self.settings.grid_points))
            offsets, axis = self._offsets[n]
            if uses_full_grid(n, self.settings):
                # separable per-UAV terms: the same costs as problem.cost(prev + offsets), to rounding
                costs = problem.grid_costs(prev_headings, axis)
            else:
                costs = problem.cost(prev_headings + offsets)
            evaluations += len(offsets)
            start = offsets[int(np.argmin(costs))]
        delta, cost, used = projected_gradient(problem, prev_headings, start, self.settings)
        headings = wrap_angle(prev_headings + delta)
        return Decision(headings, cost, evaluations + used)


CONTROLLER_NAMES = ("none", "osa", "mem", "osa-global", "mem-global")


def make_controller(name: str, scenario) -> GuardedController:
    """The controller ``name`` (built-in, ``module:Class`` or entry point) for a Scenario, guarded."""
    from .controller_registry import resolve_controller

    model = model_of(scenario)
    return GuardedController(name, resolve_controller(name)(model), model)
