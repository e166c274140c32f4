"""``osa-rh``: a receding-horizon controller planning every UAV's turns H steps ahead.

Plan: turns ``u[i, h]`` in ``[-C, C]`` for UAV i and horizon step h = 1..H, so
``psi[i, h] = psi[i, 0] + sum_{j<=h} u[i, j]`` keeps every step within the turn limit and
``p[i, h] = p[i, h-1] + V dt c(psi[i, h])``. The target's mean is predicted without
measurements, ``x_1 = x-_k``, ``x_{h+1} = A x_h``; its covariance by the EKF recursion along
the planned receiver paths:

    B_h = (P-_h)^-1 + H_h^T W H_h,   P_h = B_h^-1,   P-_{h+1} = A P_h A^T + Q,

``H_h`` the Jacobian at ``x_h`` and the receivers' planned positions and velocities, W = R^-1.
Objective (``receding.objective``): ``sum`` = ``sum_h tr(E P_h)``, ``terminal`` = ``tr(E P_H)``,
E selecting the position block: the predicted position covariance over the horizon;
``sum-full`` = ``sum_h tr(P_h)`` (position and velocity, as OSA's tr P-).

Gradient, analytic by the adjoint of the recursion: with ``G_h = dJ/dP_h`` (``G_H = w_H E``),
``dJ/dB_h = -P_h G_h P_h =: Gb_h``, ``G_{h-1} = w_{h-1} E - A^T (P-_h)^-1 Gb_h (P-_h)^-1 A``, and
``dJ/dtheta = 2 sum_a w_a dh_a^T Gb_h h_a`` for a parameter theta of row a of H_h:
the receiver's position (x, y) and, through its velocity ``V c(psi)``, its heading
(``bistatic.jacobian_heading_derivative``). ``dJ/dpsi[i, h]`` adds the position terms of
every later step (``dp[i, h']/dpsi[i, h] = V dt c_perp(psi[i, h])`` for h' >= h), and
``dJ/du[i, j] = sum_{h>=j} dJ/dpsi[i, h]`` (tests/core/test_receding.py checks it against
finite differences).

Search, each step: candidates are the previous plan shifted by one step (its last turn
repeated), straight flight, and a lattice of constant turn rates (``receding.rates`` per UAV,
a fixed pseudo-random subset when the product is too large); the best ``receding.starts`` of
them (the shifted plan always among them) are refined by the projected gradient method of
the one-step controllers (Armijo, step halving) for ``receding.iterations`` iterations, all
starts at once. The best plan's first turns are flown; the plan is kept for the next step.
"""

from __future__ import annotations

import numpy as np

from . import bistatic
from .angles import wrap_angle
from .controller_api import ControlModel, ControlStep, Decision, HeadingController

RECEDING_NAMES = ("osa-rh",)
ARMIJO = 1e-4
_E = np.diag([1.0, 1.0, 0.0, 0.0])


def _sym_inv(m: np.ndarray) -> np.ndarray:
    inv = np.linalg.inv(m)
    return 0.5 * (inv + np.swapaxes(inv, -1, -2))


class HorizonProblem:
    """The horizon objective of one step as a function of the turns (K, N, H)."""

    def __init__(self, state_pred, cov_pred, prev_positions, prev_headings, model: ControlModel,
                 horizon: int, objective: str, variances=None):
        self.n = len(prev_headings)
        self.horizon = horizon
        self.speed, self.step_length = model.speed, model.speed * model.dt
        self.a, self.q = model.transition, model.process_noise
        variances = model.measurement_variances if variances is None else variances
        self.w = 1.0 / np.asarray(variances, dtype=float)           # (2N,)
        self.prev_positions = np.asarray(prev_positions, dtype=float)
        self.prev_headings = np.asarray(prev_headings, dtype=float)
        means = [np.asarray(state_pred, dtype=float)]
        for _ in range(horizon - 1):
            means.append(self.a @ means[-1])
        self.means = means
        self.cov_pred = np.asarray(cov_pred, dtype=float)
        self.info_pred = _sym_inv(self.cov_pred)
        self.weights = np.eye(horizon)[-1] if objective == "terminal" else np.ones(horizon)
        self.select = np.eye(4) if objective == "sum-full" else _E      # which block of P_h is scored

    def paths(self, turns):
        psi = self.prev_headings[None, :, None] + np.cumsum(turns, axis=2)          # (K, N, H)
        c, s = np.cos(psi), np.sin(psi)
        direction = np.stack([c, s], axis=-1)                                        # (K, N, H, 2)
        positions = self.prev_positions[None, :, None, :] + self.step_length * np.cumsum(direction, axis=2)
        return psi, direction, positions

    def evaluate(self, turns, gradient: bool = False):
        """Costs (K,) and, if ``gradient``, dJ/du (K, N, H)."""
        turns = np.asarray(turns, dtype=float)
        k, n, horizon = turns.shape
        psi, direction, positions = self.paths(turns)
        velocity = self.speed * direction
        cost = np.zeros(k)
        info_pred = np.broadcast_to(self.info_pred, (k, 4, 4))
        saved = []
        for h in range(horizon):
            big_h = bistatic.jacobian_batch(np.broadcast_to(self.means[h], (k, 4)), positions[:, :, h], velocity[:, :, h])
            wh = big_h * self.w[None, :, None]
            post = _sym_inv(info_pred + np.swapaxes(big_h, 1, 2) @ wh)
            cost = cost + self.weights[h] * np.einsum("kii->k", post * self.select)
            saved.append((info_pred, post, big_h))
            if h + 1 < horizon:
                info_pred = _sym_inv(self.a @ post @ self.a.T + self.q)
        if not gradient:
            return cost, None
        d_psi = np.zeros((k, n, horizon))
        g_pos = np.zeros((k, n, horizon, 2))
        g = np.zeros((k, 4, 4))
        unit = np.eye(2)
        for h in reversed(range(horizon)):
            info_h, post, big_h = saved[h]
            g = g + self.weights[h] * self.select
            gb = -post @ g @ post                                                     # dJ/dB_h
            gbh = big_h @ gb                                                          # rows Gb h_a, (K, 2N, 4)
            state = self.means[h]
            pos, vel = positions[:, :, h], velocity[:, :, h]
            for axis, (dpos, dvel) in enumerate(((unit[0], 0.0 * unit[0]), (unit[1], 0.0 * unit[1]))):
                d_delay, d_doppler = bistatic.jacobian_heading_derivative(
                    state, pos, vel, np.broadcast_to(dpos, pos.shape), np.broadcast_to(dvel, vel.shape))
                g_pos[:, :, h, axis] = self._contract(d_delay, d_doppler, gbh)
            perp = np.stack([-direction[:, :, h, 1], direction[:, :, h, 0]], axis=-1)
            d_delay, d_doppler = bistatic.jacobian_heading_derivative(state, pos, vel, 0.0 * perp, self.speed * perp)
            d_psi[:, :, h] = self._contract(d_delay, d_doppler, gbh)
            g = -self.a.T @ info_h @ gb @ info_h @ self.a                             # dJ/dP_{h-1} through P-_h
        later = np.flip(np.cumsum(np.flip(g_pos, axis=2), axis=2), axis=2)           # sum over h' >= h
        perp = np.stack([-direction[..., 1], direction[..., 0]], axis=-1)
        d_psi = d_psi + self.step_length * np.sum(later * perp, axis=-1)
        return cost, np.flip(np.cumsum(np.flip(d_psi, axis=2), axis=2), axis=2)

    def _contract(self, d_delay, d_doppler, gbh):
        """``2 sum_a w_a dh_a^T Gb h_a`` per UAV from the derivatives of its delay and Doppler rows (K, N, 4)."""
        n = self.n
        return 2.0 * (self.w[:n] * np.sum(d_delay * gbh[:, :n], axis=-1)
                      + self.w[n:] * np.sum(d_doppler * gbh[:, n:], axis=-1))


class RecedingHorizonController(HeadingController):
    """``osa-rh`` (module docstring); settings from the scenario's ``receding.*`` parameters."""

    def __init__(self, model: ControlModel, name: str = "osa-rh"):
        super().__init__(model)
        sc = model.scenario
        self.name = name
        self.horizon = int(sc.receding_horizon)
        self.objective = sc.receding_objective
        self.iterations = int(sc.receding_iterations)
        self.starts = int(sc.receding_starts)
        self.rates = int(sc.receding_rates)
        self.max_backtracks = int(sc.gradient_max_backtracks)
        self.tolerance = float(sc.gradient_tolerance)
        self.plan_turns: dict[tuple, np.ndarray] = {}     # active set -> last plan (N_active, H)
        self._lattice: dict[int, np.ndarray] = {}

    def lattice(self, n: int) -> np.ndarray:
        """Constant-turn-rate plans (L, n): every combination of ``rates`` rates, or 64 fixed random ones."""
        if n not in self._lattice:
            axis = np.linspace(-self.model.turn_limit, self.model.turn_limit, self.rates)
            if self.rates ** n <= 256:
                grid = np.stack(np.meshgrid(*([axis] * n), indexing="ij"), axis=-1).reshape(-1, n)
            else:
                grid = axis[np.random.default_rng(0).integers(0, self.rates, (64, n))]
            self._lattice[n] = grid
        return self._lattice[n]

    def plan(self, step: ControlStep) -> Decision:
        active = step.active
        n_all = step.headings.size
        variances = self.model.measurement_variances
        sub_var = np.concatenate([variances[:n_all][active], variances[n_all:][active]])
        problem = HorizonProblem(step.state, step.covariance, step.positions[active], step.headings[active],
                                 self.model, self.horizon, self.objective, sub_var)
        turns, cost, evaluations = self.search(problem, tuple(active.tolist()))
        headings = step.headings.copy()
        headings[active] = wrap_angle(step.headings[active] + turns[:, 0])
        return Decision(headings, float(cost), evaluations)

    def search(self, problem: HorizonProblem, key: tuple):
        n, horizon, c = problem.n, self.horizon, self.model.turn_limit
        rates = self.lattice(n)
        candidates = [np.repeat(rates[:, :, None], horizon, axis=2)]
        previous = self.plan_turns.get(key)
        warm = None
        if previous is not None and previous.shape == (n, horizon):
            warm = np.concatenate([previous[:, 1:], previous[:, -1:]], axis=1)[None]
            candidates.insert(0, warm)
        candidates = np.concatenate(candidates)
        costs, _ = problem.evaluate(candidates)
        evaluations = len(candidates)
        order = np.argsort(costs, kind="stable")
        chosen = list(order[: self.starts])
        if warm is not None and 0 not in chosen:
            chosen[-1] = 0
        x = candidates[chosen]
        cost, grad = problem.evaluate(x, gradient=True)
        evaluations += len(x)
        ladder = 0.5 ** np.arange(self.max_backtracks + 1)
        active = np.ones(len(x), dtype=bool)
        for _ in range(self.iterations):
            steepest = np.max(np.abs(grad), axis=(1, 2))
            active &= np.isfinite(steepest) & (steepest > 0.0)
            if not active.any():
                break
            idx = np.flatnonzero(active)
            direction = grad[idx] * (2.0 * c / steepest[idx])[:, None, None]
            trials = np.clip(x[idx, None] - ladder[None, :, None, None] * direction[:, None], -c, c)   # (A, L, N, H)
            decrease = np.sum((x[idx, None] - trials) * grad[idx, None], axis=(2, 3))
            trial_cost, _ = problem.evaluate(trials.reshape(-1, n, horizon))
            trial_cost = trial_cost.reshape(len(idx), len(ladder))
            evaluations += trial_cost.size
            ok = (decrease > 0.0) & (trial_cost <= cost[idx, None] - ARMIJO * decrease)
            moved = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            new = trials[np.arange(len(idx)), first]
            step_size = np.max(np.abs(new - x[idx]), axis=(1, 2))
            for j, (m, i) in enumerate(zip(moved, idx)):
                if not m or step_size[j] < self.tolerance:
                    active[i] = False
                if m:
                    x[i] = new[j]
                    cost[i] = trial_cost[j, first[j]]
            still = np.flatnonzero(active)
            if still.size:
                _, grad_still = problem.evaluate(x[still], gradient=True)
                grad[still] = grad_still
                evaluations += still.size
        best = int(np.argmin(cost))
        self.plan_turns = {key: x[best].copy()}
        return x[best], cost[best], evaluations
