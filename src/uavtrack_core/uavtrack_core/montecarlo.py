"""Monte-Carlo runs of many seeds at once: ``simulate`` for a stack of S seeds in lockstep.

Each step does, for all seeds together, what is the same arithmetic for every seed: the
EKF predict and update (``ekf.predict_many``/``update_many``), the controller's search
(``controllers.choose_blocks``: the projected-gradient search with a per-seed mask for the seeds
still going, and the global grid; ``simulate_together`` flies several controllers on the same
seeds in one stack, one search for those that share an objective), the NIS gate (``gating.pair_nis_many``), the UAVs' flight
and clean measurements, and afterwards the metrics (``metrics.pcrlb_many``). What differs from
seed to seed in its control flow runs per seed: a gated or repaired update, and a controller
without ``choose_many`` (``osa-rh``, user controllers: one instance per seed, as they may keep
state; ``osa-rh``'s ``plan_stacked`` plans for all of them at once). The truth and the measurement noise do not depend on the controller and are drawn up
front, from the same streams and in the same order as ``simulate``.

Every stacked operation is element-wise or a per-slice matmul/solve, and the Tracker uses
the same functions for its one filter (the controller's ``choose`` is ``choose_many`` at
S = 1), so each seed's numbers equal ``simulate(scenario, controller, seed)`` bit for bit,
whatever the other seeds or controllers in the stack (tests/core/test_montecarlo.py).
``step_seconds`` of a seed is its share of the step (one over the rows of the stack; its own
search time for a per-seed controller).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import ekf, gating, metrics
from .agents import TargetTruth, UavAgent, initial_estimate
from .angles import yaw_through_quaternion
from .controller_api import choose_many_together
from .controller_registry import make_controller
from .controllers import Controller, choose_blocks
from .uav import heading_vector, limit_headings


@dataclass
class SeedRuns:
    """Per-step records of S seeds of one controller; index 0 of the step axis is the initial state."""

    controller: str
    seeds: list
    truth: np.ndarray           # (S, T+1, 4)
    estimate: np.ndarray        # (S, T+1, 4)
    covariance: np.ndarray      # (S, T+1, 4, 4)
    uav_positions: np.ndarray   # (S, T+1, N, 2)
    uav_headings: np.ndarray    # (S, T+1, N)
    cost: np.ndarray            # (S, T+1)
    shadow_cost: np.ndarray     # (S, T+1), NaN where no shadow was evaluated
    step_seconds: np.ndarray    # (S, T+1)

    def run_metrics(self, scenario) -> list:
        """One :class:`metrics.RunMetrics` per seed (the PCRLB recursion stacked over the seeds)."""
        bound = metrics.pcrlb_many(self.truth, self.uav_positions, self.uav_headings, scenario)
        out = []
        for i, seed in enumerate(self.seeds):
            err = np.hypot(self.truth[i, :, 0] - self.estimate[i, :, 0], self.truth[i, :, 1] - self.estimate[i, :, 1])
            e = self.truth[i] - self.estimate[i]
            nees = np.einsum("ki,ki->k", e, np.linalg.solve(self.covariance[i], e[..., None])[..., 0])
            final = float(err[-1])
            out.append(metrics.RunMetrics(self.controller, int(seed), err ** 2, nees, bound[i],
                                          self.step_seconds[i].copy(), final,
                                          bool(not np.isfinite(final) or final > scenario.divergence_threshold)))
        return out


def _yaw_round_trip(headings: np.ndarray) -> np.ndarray:
    """``yaw_through_quaternion`` of every entry (math.atan2: numpy's arctan2 rounds differently)."""
    return np.array([yaw_through_quaternion(h) for h in headings.ravel().tolist()]).reshape(headings.shape)


_DRAWS: dict = {}


def _draws(scenario, seed: int, steps: int):
    """A seed's truth (T+1, 4) and measurement noise (T+1, N, 2), as ``simulate`` draws them. Kept for
    the other controllers flown on the same seeds in this process (they do not depend on the controller)."""
    key = (id(scenario), seed, steps)
    found = _DRAWS.get(key)
    if found is not None and found[0] is scenario:
        return found[1]
    truth = np.empty((steps + 1, 4))
    noise = np.empty((steps + 1, scenario.n_uavs, 2))
    target = TargetTruth(scenario, seed)
    truth[0] = target.state
    for k in range(1, steps + 1):
        truth[k] = target.step()
    for j in range(scenario.n_uavs):
        agent = UavAgent(scenario, j, seed)
        noise[1:, j] = agent.noise_std * agent.rng.standard_normal((steps, 2))
    if len(_DRAWS) > 256:
        _DRAWS.clear()
    _DRAWS[key] = (scenario, (truth, noise))
    return truth, noise


def simulate_seeds(scenario, controller: str, seeds, steps: int | None = None, shadow: str | None = None,
                   shadow_seeds=()) -> SeedRuns:
    """Fly ``controller`` for every seed in ``seeds`` (``simulate`` per seed, stacked).

    ``shadow`` names a controller evaluated, without being flown, at every state of the
    seeds in ``shadow_seeds`` (its objective in ``shadow_cost``), as ``simulate(shadow=...)``;
    one that stacks is evaluated after the run, for all those states at once.
    """
    return simulate_together(scenario, [controller], seeds, steps, {controller: shadow} if shadow else None,
                             shadow_seeds)[0]


def simulate_together(scenario, controllers, seeds, steps: int | None = None, shadows: dict | None = None,
                      shadow_seeds=()) -> list:
    """``simulate_seeds`` of several controllers on the same seeds in one stack (controller-major rows):
    the built-in ones plan in one call (``controllers.choose_blocks``: one search for osa and osa-global),
    the filter, flight and measurements are stacked over all rows. ``shadows`` maps a controller to
    its shadow. One :class:`SeedRuns` per controller, each seed's numbers those of ``simulate``.

    Step k = 1..T, as ``simulate``: predict ``x-_k, P-_k``; plan ``Psi_k`` (and record the shadows'
    costs); the UAVs fly it and measure the truth of step k; the base updates."""
    seeds = [int(s) for s in seeds]
    names = list(controllers)
    steps = scenario.steps if steps is None else int(steps)
    count = len(seeds) * len(names)
    transition, process_noise = scenario.transition, scenario.process_noise
    variances = scenario.measurement_variances
    gate = gating.gate_threshold(scenario.gate_probability)
    planners = _planners(scenario, names, seeds, shadows, shadow_seeds)
    truth, noise = _stacked_draws(scenario, seeds, len(names), steps)
    runs = _empty_runs(names, seeds, truth, scenario.n_uavs)
    state, cov, position, heading = _initial_stack(scenario, seeds, len(names))
    runs.estimate[:, 0], runs.covariance[:, 0] = state, cov
    runs.uav_positions[:, 0], runs.uav_headings[:, 0] = position, heading
    seen_heading = _yaw_round_trip(heading)
    commands = np.empty((count, scenario.n_uavs))
    search_seconds = np.empty(count)
    for k in range(1, steps + 1):
        started = time.perf_counter()
        state_pred, cov_pred = ekf.predict_many(state, cov, transition, process_noise)
        _plan_step(planners, k, state_pred, cov_pred, position, seen_heading, commands, search_seconds, runs.cost)
        t_shadow = time.perf_counter()
        _shadow_step(planners, k, state_pred, cov_pred, position, seen_heading, runs.shadow_cost)
        shadow_seconds = time.perf_counter() - t_shadow
        heading, position, velocity = _fly(scenario, heading, position, commands)
        z = _measure(truth[:, k], noise[:, k], position, velocity)
        seen_heading = _yaw_round_trip(heading)
        seen_velocity = scenario.uav_speed * heading_vector(seen_heading)
        state, cov = _update(state_pred, cov_pred, z, position, seen_velocity, variances, gate)
        shared = (time.perf_counter() - started - shadow_seconds - search_seconds.sum()) / count
        runs.step_seconds[:, k] = search_seconds + shared
        runs.estimate[:, k], runs.covariance[:, k] = state, cov
        runs.uav_positions[:, k], runs.uav_headings[:, k] = position, heading
    for chooser, rows, inputs in planners.shadowed:
        if inputs:
            runs.shadow_cost[rows, 1:] = _stacked_costs(chooser, inputs).T
    blocks = planners.blocks
    return [SeedRuns(name, list(seeds), *(getattr(runs, f)[blocks[i]] for f in _RECORDS)) for i, name in enumerate(names)]


@dataclass
class _Planners:
    """Who plans which rows of the stack. Rows are controller-major: controller i's seeds are rows
    ``blocks[i]``, seed j of it row ``i * S + j``."""

    per: int                       # seeds S: rows per controller
    guards: list                   # one GuardedController per controller
    blocks: list                   # controller i's rows, a slice
    joint: list                    # the built-in controllers (indices): all their rows in one choose_blocks call
    joint_rows: np.ndarray | None  # their rows, in the order of ``joint``
    own: dict                      # any other (index): None if its guard stacks (choose_many), else one guard per seed
    shadowed: list                 # (shadow chooser, rows of the stack, its stacked inputs per step)


def _planners(scenario, names, seeds, shadows, shadow_seeds) -> _Planners:
    """The guards of ``names`` and of their shadows. The built-in controllers plan all their rows in
    one call; any other plans its own block, and one that cannot plan for the whole stack gets one
    instance per seed: it may keep state."""
    per = len(seeds)
    count = per * len(names)
    guards = [make_controller(name, scenario) for name in names]
    blocks = [slice(i * per, (i + 1) * per) for i in range(len(names))]
    joint = [i for i, guard in enumerate(guards) if type(guard.implementation) is Controller]
    joint_rows = np.concatenate([np.arange(count)[blocks[i]] for i in joint]) if joint else None
    own = {i: None if guards[i].stacks else [guards[i]] + [make_controller(names[i], scenario) for _ in seeds[1:]]
           for i in range(len(names)) if i not in joint}
    shadow_set = set(int(x) for x in shadow_seeds)
    shadowed = []
    for i, name in enumerate(names):
        shadow = (shadows or {}).get(name)
        if shadow:
            shadowed.append((make_controller(shadow, scenario),
                             [i * per + j for j, s in enumerate(seeds) if s in shadow_set], []))
    return _Planners(per, guards, blocks, joint, joint_rows, own, shadowed)


def _stacked_draws(scenario, seeds, controllers: int, steps: int):
    """The controller-independent draws of every row, in ``simulate``'s order: truth (S * controllers,
    T+1, 4) from stream TRUTH and each UAV's measurement noise (S * controllers, T+1, N, 2)."""
    per, count = len(seeds), len(seeds) * controllers
    truth = np.empty((count, steps + 1, 4))
    noise = np.empty((count, steps + 1, scenario.n_uavs, 2))
    for j, seed in enumerate(seeds):
        truth[j::per], noise[j::per] = _draws(scenario, seed, steps)
    return truth, noise


def _empty_runs(names, seeds, truth, n_uavs: int) -> SeedRuns:
    """The records of the whole stack, to fill step by step (costs and timings NaN until set)."""
    count, records = truth.shape[0], truth.shape[1]
    return SeedRuns("+".join(names), seeds * len(names), truth, np.empty((count, records, 4)),
                    np.empty((count, records, 4, 4)), np.empty((count, records, n_uavs, 2)),
                    np.empty((count, records, n_uavs)), np.full((count, records), np.nan),
                    np.full((count, records), np.nan), np.full((count, records), np.nan))


def _initial_stack(scenario, seeds, controllers: int):
    """Step 0 of every row: each seed's initial estimate ``(x^_0, P0)`` (``agents.initial_estimate``) and
    the scenario's UAV positions (N, 2) and headings (N,)."""
    per, n = len(seeds), scenario.n_uavs
    count = per * controllers
    state = np.empty((count, 4))
    cov = np.empty((count, 4, 4))
    for j, seed in enumerate(seeds):
        state[j::per], cov[j::per] = initial_estimate(scenario, seed)
    position = np.broadcast_to(scenario.uav_initial_positions, (count, n, 2)).copy()
    heading = np.broadcast_to(scenario.uav_initial_headings, (count, n)).astype(float)
    return state, cov, position, heading


def _plan_step(planners: _Planners, k: int, state_pred, cov_pred, position, seen_heading, commands,
               search_seconds, cost) -> None:
    """Step k's headings ``Psi_k`` of every row into ``commands`` (rows, N), the controllers' objective
    into ``cost[:, k]`` and each row's share of its search time into ``search_seconds``."""
    per, blocks = planners.per, planners.blocks
    if planners.joint:
        t0 = time.perf_counter()
        rows = planners.joint_rows
        decisions = choose_many_together([planners.guards[i] for i in planners.joint], [per] * len(planners.joint),
                                         choose_blocks, state_pred[rows], cov_pred[rows], position[rows],
                                         seen_heading[rows], k)
        search_seconds[rows] = (time.perf_counter() - t0) / rows.size
        for i, decision in zip(planners.joint, decisions):
            commands[blocks[i]] = decision.headings
            cost[blocks[i], k] = decision.cost
    for i, choosers in planners.own.items():
        block = blocks[i]
        if choosers is None:
            t0 = time.perf_counter()
            decision = planners.guards[i].choose_many(state_pred[block], cov_pred[block], position[block],
                                                      seen_heading[block], index=k)
            search_seconds[block] = (time.perf_counter() - t0) / per
            commands[block] = decision.headings
            cost[block, k] = decision.cost
            continue
        stacked = getattr(choosers[0], "plan_stacked", None)    # a controller that plans every seed at once (osa-rh)
        if stacked is not None:
            stacked([c.implementation for c in choosers], state_pred[block], cov_pred[block], position[block],
                    seen_heading[block], k)
        for j, row in enumerate(range(block.start, block.stop)):
            t0 = time.perf_counter()
            decision = choosers[j].choose(state_pred[row], cov_pred[row], position[row], seen_heading[row], index=k)
            search_seconds[row] = time.perf_counter() - t0
            commands[row] = decision.headings
            cost[row, k] = decision.cost


def _shadow_step(planners: _Planners, k: int, state_pred, cov_pred, position, seen_heading, shadow_cost) -> None:
    """The shadows at step k's state: one that stacks keeps its inputs (it does not steer the run: it is
    evaluated for every recorded step at once, after the run); any other's cost goes to ``shadow_cost[:, k]``."""
    for chooser, rows, inputs in planners.shadowed:
        if chooser.stacks:
            inputs.append((state_pred[rows], cov_pred[rows], position[rows], seen_heading[rows]))
        else:
            for row in rows:
                shadow_cost[row, k] = chooser.choose(state_pred[row], cov_pred[row], position[row],
                                                     seen_heading[row]).cost


def _fly(scenario, heading, position, commands):
    """The UAVs fly the commands as they arrive (through a quaternion), each turn clamped to C:
    ``psi_k = limit(psi_{k-1}, Psi_k)``, ``p_k = p_{k-1} + V dt c(psi_k)``, velocity ``V c(psi_k)``."""
    heading = limit_headings(heading, _yaw_round_trip(commands), scenario.turn_limit)[0]
    direction = heading_vector(heading)
    position = position + (scenario.uav_speed * scenario.dt) * direction
    return heading, position, scenario.uav_speed * direction


def _measure(truth, noise, position, velocity) -> np.ndarray:
    """Each row's measurements ``[tau_1..tau_N, f_1..f_N]`` of the truth (rows, 4) by receivers at
    ``position`` moving at ``velocity`` (rows, N, 2), plus ``noise`` (rows, N, 2): ``tau_i = r0 + r_i``,
    ``f_i = v.p / r0 + (v - u_i).d_i / r_i`` (``bistatic``)."""
    n = position.shape[1]
    tx, ty, tvx, tvy = (truth[:, j:j + 1] for j in range(4))
    r0 = np.sqrt(tx * tx + ty * ty)
    dx, dy = tx - position[..., 0], ty - position[..., 1]
    ri = np.sqrt(dx * dx + dy * dy)
    z = np.empty((position.shape[0], 2 * n))
    z[:, :n] = r0 + ri + noise[:, :, 0]
    z[:, n:] = ((tvx * tx + tvy * ty) / r0 + ((tvx - velocity[..., 0]) * dx + (tvy - velocity[..., 1]) * dy) / ri
                + noise[:, :, 1])
    return z


def _update(state_pred, cov_pred, z, position, seen_velocity, variances, gate: float):
    """The base's update, with the gate of ``Tracker.update``: the rows whose UAVs all pass the NIS gate
    take the stacked update; a row with a gated UAV is updated alone with the accepted ones, and a P
    that is not finite or not Cholesky-factorable is repaired (``gating.guard_covariance``)."""
    ones = np.ones(state_pred.shape[0], dtype=bool)
    if gate < np.inf:
        nis = gating.pair_nis_many(state_pred, cov_pred, z, position, seen_velocity, variances)
        ones = np.all(np.isfinite(nis) & (nis <= gate), axis=1)
    state, cov, _, _, _ = ekf.update_many(state_pred, cov_pred, z, position, seen_velocity, variances)
    for i in np.flatnonzero(~ones):
        accepted = np.flatnonzero(np.isfinite(nis[i]) & (nis[i] <= gate))
        result = ekf.update(state_pred[i], cov_pred[i], z[i], position[i], seen_velocity[i], variances, accepted)
        state[i], cov[i] = result.state, result.covariance
    if not np.all(np.isfinite(cov)) or not _all_cholesky(cov):
        for i in range(state.shape[0]):
            cov[i], _ = gating.guard_covariance(cov[i])
    return state, cov


_RECORDS = ("truth", "estimate", "covariance", "uav_positions", "uav_headings", "cost", "shadow_cost", "step_seconds")


def _stacked_costs(chooser, inputs, batch: int = 512) -> np.ndarray:
    """``chooser.choose_many(...).cost`` of every step's inputs (T lists of R filters), (T, R), in batches."""
    steps, rows = len(inputs), len(inputs[0][0])
    stacked = [np.concatenate([step[j] for step in inputs]) for j in range(4)]   # step-major, (T * R, ...)
    costs = np.concatenate([chooser.choose_many(*(a[start:start + batch] for a in stacked)).cost
                            for start in range(0, steps * rows, batch)])
    return costs.reshape(steps, rows)


def _all_cholesky(cov: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(cov)
        return True
    except np.linalg.LinAlgError:
        return False
