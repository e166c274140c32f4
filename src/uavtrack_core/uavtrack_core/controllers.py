"""The built-in heading controllers none, osa, mem, osa-global and mem-global (the paper's five).

Each implements the interface of ``controller_api`` (``plan(step)``) and returns headings within
the turn limit C of the previous ones. Selection by name, and the guard around every controller,
is ``controller_registry.make_controller``.

* ``osa`` / ``mem``: the paper's search. A projected first-order gradient method
  in the offsets ``delta = Psi - Psi_prev`` over the box ``[-C, C]^N``, started at
  ``delta = 0`` (the previous headings): each iteration steps along ``-grad J``
  with step ``alpha_j = alpha_0 / 2^j`` (``alpha_0`` moves by 2C the steepest heading that can
  move: one at a limit that ``-grad J`` pushes outwards is held by the projection), projects onto
  the box, and takes the first ``j`` with Armijo decrease ``J(new) <= J - 1e-4 grad.(delta - new)``.
  It stops when no step decreases J, the step falls below ``gradient.tolerance``, or after
  ``gradient.max_iterations``.
* ``osa-global`` / ``mem-global``: the best of a dense grid of
  ``global_search.grid_points`` offsets per UAV (a scrambled Sobol set of the largest power of two within
  ``global_search.max_candidates`` points when the grid would be larger), then the
  same gradient search from it. It tells how far the local search falls short.
  The full grid's B comes from per-UAV terms of the information matrix, added in the
  order of a direct evaluation (``StepProblem.grid_best``): exact, and the grid is cheap.
  Default 21 points (3 degrees apart at C = 30 degrees): see paper_scenario.yaml for
  the measured trade against 41 and 81 points.

``Controller.choose_many`` plans for S filters at once (the Monte-Carlo seeds): the search
runs on the stacked problems (``objectives.StepProblem``) with a mask of those still going,
so each filter's headings are those ``choose`` (which is ``choose_many`` at S = 1) gives it.
``choose_blocks`` does this for the filters of several controllers: those with the same
objective, settings and model (osa and osa-global) share one stacked search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .angles import wrap_angle
from .controller_api import ControlModel, ControlStep, Decision, HeadingController
from .objectives import PROBLEMS, StepProblem
from .projection import ARMIJO, held_at_limit


@dataclass(frozen=True)
class SearchSettings:
    turn_limit: float
    max_iterations: int = 20
    max_backtracks: int = 8
    tolerance: float = 1e-6
    grid_points: int = 21
    max_candidates: int = 20000


def _first_max(values: np.ndarray) -> np.ndarray:
    """``max`` over the last axis of values >= 0 (or NaN) as Python's ``max`` of a sequence takes it: NaN
    if the first is NaN (no later value compares greater), else the largest of the others that are not
    NaN (``fmax`` skips them) and the first."""
    first = values[..., 0]
    top = np.fmax.reduce(values, axis=-1)   # a maximum has no rounding: any order of the fold gives it
    return np.where(np.isnan(first), first, top)


def projected_gradient(problem: StepProblem, previous: np.ndarray, start: np.ndarray,
                       settings: SearchSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimise each of the S stacked problems over offsets in ``[-C, C]^N`` from ``start`` (S, N);
    returns offsets (S, N), costs (S,) and evaluation counts (S,).

    Each iteration evaluates the whole backtracking ladder of every problem at once and takes the
    first step with Armijo decrease, which is the step the sequential ladder stops at (the count
    of evaluations is the sequential one's). The gradient there comes from the same evaluation.
    A problem that has stopped keeps its iterate while the others go on: every operation is
    element-wise over the problems, so each one's iterates are those it would have alone.
    """
    c = float(settings.turn_limit)
    previous = np.asarray(previous, dtype=float)
    count = previous.shape[0]
    delta = np.minimum(c, np.maximum(-c, np.asarray(start, dtype=float)))
    first = problem.evaluate((previous + delta)[:, None, :])
    cost = first.cost[:, 0]
    grad = first.gradient()[:, 0]
    evaluations = np.ones(count, dtype=int)
    scale0 = 2.0 * c
    ladder = np.array([0.5 ** j for j in range(settings.max_backtracks + 1)])[None, :, None]
    ladder_index = np.arange(ladder.shape[1])[None, :]
    # the problems still going, compacted: their rows of the full arrays are ``rows``
    rows = np.arange(count)
    out_delta, out_cost, out_evaluations = delta.copy(), cost.copy(), evaluations.copy()
    part, prev = problem, previous

    def settle(keep):
        """Record the problems that stop (``~keep``) and drop them from the compacted set."""
        nonlocal rows, part, prev, delta, cost, grad, evaluations
        stop = ~keep
        done = rows[stop]
        out_delta[done], out_cost[done], out_evaluations[done] = delta[stop], cost[stop], evaluations[stop]
        rows, prev, delta, cost, grad, evaluations = rows[keep], prev[keep], delta[keep], cost[keep], grad[keep], evaluations[keep]
        part = part.subset(keep)

    with np.errstate(all="ignore"):
        for _ in range(settings.max_iterations):
            steepest = _first_max(np.where(held_at_limit(delta, grad, c), 0.0, np.abs(grad)))
            keep = np.isfinite(steepest) & (steepest != 0.0)
            if np.count_nonzero(keep) < rows.size:
                settle(keep)
                steepest = steepest[keep]
            if rows.size == 0:
                break
            direction = grad * (scale0 / steepest)[:, None]
            trial = np.minimum(c, np.maximum(-c, delta[:, None, :] - ladder * direction[:, None, :]))   # (S, L, N)
            decrease = _ordered_sum((delta[:, None, :] - trial) * grad[:, None, :])           # (S, L)
            tried = decrease > 0.0
            evaluation = part.evaluate(prev[:, None, :] + trial)
            accepted = tried & (evaluation.cost <= cost[:, None] - ARMIJO * decrease)
            pick = accepted.argmax(axis=1)                   # the first accepted step (0 if none)
            at = np.arange(rows.size)
            found = accepted[at, pick]
            # the sequential ladder tries the steps up to the accepted one, or all of them
            last = np.where(found, pick, ladder_index.size - 1)
            evaluations += np.add.reduce(tried & (ladder_index <= last[:, None]), axis=1)
            new = trial[at, pick]
            step = _first_max(np.abs(new - delta))
            delta = np.where(found[:, None], new, delta)
            cost = np.where(found, evaluation.cost[at, pick], cost)
            keep = found & ~(step < settings.tolerance)
            kept = np.count_nonzero(keep)
            if kept:
                grad = evaluation.gradient(pick)        # rows that stop here are dropped below
                evaluations += keep
            if kept < rows.size:
                settle(keep)
            if rows.size == 0:
                break
        out_delta[rows], out_cost[rows], out_evaluations[rows] = delta, cost, evaluations
    return out_delta, out_cost, out_evaluations


def _ordered_sum(terms: np.ndarray) -> np.ndarray:
    """``sum`` over the last axis in index order, as Python's ``sum`` of the N terms (numpy's ``sum`` adds
    pairwise)."""
    return np.add.accumulate(terms, axis=-1)[..., -1]   # accumulate adds in index order, one term at a time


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
    from scipy.stats import qmc  # imported only when needed: scipy.stats takes ~0.3 s to import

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
        if name != "none" and name.removesuffix("-global") not in PROBLEMS:
            raise ValueError(f"unknown controller {name!r}: Controller implements 'none', an objective "
                             f"({', '.join(PROBLEMS)}) and an objective's global search ('<objective>-global')")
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
        """The step's optimisation problem, one or stacked (``objective`` defaults to this controller's;
        ``variances``, ordered ``[tau_1..tau_M, f_1..f_M]``, to the model's for all N UAVs)."""
        kind = objective or self.objective
        speed, dt, model_variances, transition, process_noise = self.problem_model
        return PROBLEMS[kind](state_pred, cov_pred, prev_positions, speed, dt,
                              model_variances if variances is None else variances, transition, process_noise)

    def choose(self, state_pred, cov_pred, prev_positions, prev_headings, active=None) -> Decision:
        """Headings for every UAV. With ``active`` (indices), only those UAVs are planned for: the
        objective counts their measurements alone (a lost UAV adds none) and the others hold heading."""
        prev_headings = np.asarray(prev_headings, dtype=float)
        n_all = prev_headings.size
        variances = None
        if active is not None and len(active) < n_all:
            active = np.asarray(active, dtype=int)
            headings = prev_headings.copy()
            if self.objective is None or active.size == 0:
                return Decision(headings, float("nan"), 0)
            model_variances = self.problem_model[2]
            variances = np.concatenate([model_variances[:n_all][active], model_variances[n_all:][active]])
            sub = self.choose_many(np.asarray(state_pred, dtype=float)[None], np.asarray(cov_pred, dtype=float)[None],
                                   np.asarray(prev_positions, dtype=float)[active][None], prev_headings[active][None],
                                   variances)
            headings[active] = sub.headings[0]
            return Decision(headings, float(sub.cost[0]), int(sub.evaluations[0]))
        many = self.choose_many(np.asarray(state_pred, dtype=float)[None], np.asarray(cov_pred, dtype=float)[None],
                                np.asarray(prev_positions, dtype=float)[None], prev_headings[None])
        return Decision(many.headings[0], float(many.cost[0]), int(many.evaluations[0]))

    def choose_many(self, states, covariances, prev_positions, prev_headings, variances=None) -> Decision:
        """``choose`` for S stacked filters (every UAV active): states (S, 4), covariances (S, 4, 4),
        prev_positions (S, N, 2), prev_headings (S, N); a Decision of arrays (S, N), (S,), (S,).
        Each filter's headings are those ``choose`` gives it alone."""
        count = np.shape(prev_headings)[0]
        return choose_blocks([self], [count], states, covariances, prev_positions, prev_headings, variances)

    @property
    def search_key(self):
        """Controllers with equal keys search the same objective with the same settings and model:
        their filters can share one stacked search (``choose_blocks``)."""
        speed, dt, variances, transition, process_noise = self.problem_model
        return (self.objective, self.settings, speed, dt, variances.tobytes(),
                np.asarray(transition, dtype=float).tobytes(), np.asarray(process_noise, dtype=float).tobytes())

    def global_start(self, problem: StepProblem, prev_headings: np.ndarray) -> tuple[np.ndarray, int]:
        """The best offsets (S, N) of the global grid (or Sobol set) for the S problems, and its size."""
        n = prev_headings.shape[1]
        if n not in self._offsets:
            c = self.settings.turn_limit
            self._offsets[n] = (candidate_offsets(n, self.settings), np.linspace(-c, c, self.settings.grid_points))
        offsets, axis = self._offsets[n]
        if uses_full_grid(n, self.settings):
            # separable per-UAV terms of B: the same values as evaluating prev + offsets
            best = problem.grid_best(prev_headings, axis)
        else:
            best = np.argmin(problem.costs(prev_headings[:, None, :] + offsets[None]), axis=1)
        return offsets[best], len(offsets)


def choose_blocks(controllers, sizes, states, covariances, prev_positions, prev_headings, variances=None) -> Decision:
    """``choose_many`` of several controllers at once: the first ``sizes[0]`` filters (rows) are
    ``controllers[0]``'s, the next ``sizes[1]`` ``controllers[1]``'s, and so on. The filters of the
    controllers with one ``search_key`` (osa and osa-global, say) run one stacked gradient search,
    each from its own start (the global ones' from their grid's best); every operation is element-wise
    over the rows, so each filter's headings are those its controller's ``choose`` gives it alone."""
    prev_headings = np.asarray(prev_headings, dtype=float)
    headings = prev_headings.copy()
    cost = np.full(prev_headings.shape[0], np.nan)
    evaluations = np.zeros(prev_headings.shape[0], dtype=int)
    bounds = np.cumsum([0] + [int(size) for size in sizes])
    groups: dict = {}
    for controller, lo, hi in zip(controllers, bounds[:-1].tolist(), bounds[1:].tolist()):
        if controller.objective is not None and hi > lo:
            groups.setdefault(controller.search_key, []).append((controller, lo, hi))
    for members in groups.values():
        lead = members[0][0]
        rows = np.concatenate([np.arange(lo, hi) for _, lo, hi in members])
        prev = prev_headings[rows]
        problem = lead.problem(np.asarray(states, dtype=float)[rows], np.asarray(covariances, dtype=float)[rows],
                               np.asarray(prev_positions, dtype=float)[rows], variances=variances)
        start = np.zeros_like(prev)
        used = np.zeros(rows.size, dtype=int)
        at = 0
        for controller, lo, hi in members:
            block = slice(at, at + hi - lo)
            at += hi - lo
            if controller.is_global:
                start[block], used[block] = controller.global_start(problem.subset(block), prev[block])
        delta, cost[rows], evaluations[rows] = projected_gradient(problem, prev, start, lead.settings)
        evaluations[rows] += used
        headings[rows] = wrap_angle(prev + delta)
    return Decision(headings, cost, evaluations)
