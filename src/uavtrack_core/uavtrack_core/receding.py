"""``osa-rh``: a receding-horizon controller planning every UAV's turns H steps ahead.

Plan: turns ``u[i, h]`` in ``[-C, C]`` for UAV i and horizon step h = 1..H, so
``psi[i, h] = psi[i, 0] + sum_{j<=h} u[i, j]`` keeps every step within the turn limit and
``p[i, h] = p[i, h-1] + V dt c(psi[i, h])``. The target's mean is predicted without
measurements, ``x_1 = x-_k``, ``x_{h+1} = A x_h``; its covariance by the EKF recursion along
the planned receiver paths:

    M_h = H_h^T W H_h,   P_h = (P-_h^-1 + M_h)^-1 = (I + P-_h M_h)^-1 P-_h =: T_h P-_h,
    P-_{h+1} = A P_h A^T + Q,

``H_h`` the Jacobian at ``x_h`` and the receivers' planned positions and velocities, W = R^-1.
Objective (``receding.objective``), ``J = sum_h w_h phi(P_h)``: ``sum`` = ``sum_h tr(E P_h)``,
``terminal`` = ``tr(E P_H)``, E selecting the position block (the predicted position covariance
over the horizon); ``sum-full`` = ``sum_h tr(P_h)`` (position and velocity, as OSA's tr P-);
``max-eig`` = ``sum_h lambda_max(E P_h E)`` (the worst position direction).

Gradient, analytic by the adjoint of the recursion: with ``G_h = dJ/dP_h`` (``G_H = w_H dphi_H``),
``dJ/dM_h = -P_h G_h P_h``, ``dJ/dP-_h = T_h^T G_h T_h`` and
``G_{h-1} = w_{h-1} dphi_{h-1} + A^T T_h^T G_h T_h A``. ``dJ/dH_h = 2 W H_h dJ/dM_h`` gives, per
receiver, coefficients ``a`` on ``e_i`` (delay row ``[e0 + e_i, 0]``, Doppler velocity part) and
``b`` on ``q_i = (I - e_i e_i^T) s_i / r_i`` (``d_i = x - p_i = r_i e_i``, ``s_i = v - u_i``), whose
derivatives in ``d_i`` and ``s_i`` are closed forms; the receiver's position enters through
``d_i`` and, through its velocity ``u_i = V c(psi)``, its heading. ``dJ/dpsi[i, h]`` adds the
position terms of every later step (``dp[i, h']/dpsi[i, h] = V dt c_perp(psi[i, h])`` for
h' >= h), and ``dJ/du[i, j] = sum_{h>=j} dJ/dpsi[i, h]`` (tests/core/test_receding.py checks it
against finite differences). The receiver geometry and ``M_h`` of all h are computed at once;
only the recursion and its adjoint loop over h.

Search, each step: candidates are the previous plan shifted by one step (its last turn
repeated), straight flight, and a lattice of constant turn rates (``receding.rates`` per UAV,
a fixed pseudo-random subset when the product is too large); the best ``receding.starts`` of
them (the shifted plan always among them) are refined by the projected gradient method of
the one-step controllers (Armijo, step halving) for ``receding.iterations`` iterations, all
starts at once. The best plan's first turns are flown; the plan is kept for the next step.
A :class:`HorizonProblem` may hold S situations (``evaluate(rows=...)``): ``plan_stacked``
plans S seeds of ``montecarlo.simulate_seeds`` in one search whose arithmetic is row by row,
so each seed's plan equals its own ``plan`` bit for bit.
"""

from __future__ import annotations

import numpy as np

from .angles import wrap_angle
from .controller_api import ControlModel, ControlStep, Decision, HeadingController
from .projection import ARMIJO, held_at_limit

OBJECTIVES = ("sum", "terminal", "sum-full", "max-eig")
_E = np.diag([1.0, 1.0, 0.0, 0.0])


class HorizonProblem:
    """The horizon objective of one step as a function of the turns (K, N, H)."""

    def __init__(self, state_pred, cov_pred, prev_positions, prev_headings, model: ControlModel,
                 horizon: int, objective: str, variances=None, means=None):
        """One situation (``state_pred`` (4,), ...) or a stack of S (``state_pred`` (S, 4), ``cov_pred``
        (S, 4, 4), ``prev_positions`` (S, N, 2), ``prev_headings`` (S, N)); ``evaluate(rows=...)`` says
        which situation each candidate plan belongs to. ``means`` (S, H, 4) replaces the predicted
        target means ``A^h x-_k`` (scripts/probe_receding_bound.py plans on the true future states)."""
        if objective not in OBJECTIVES:
            raise ValueError(f"receding objective '{objective}' is not one of {', '.join(OBJECTIVES)}")
        states = np.asarray(state_pred, dtype=float)
        single = states.ndim == 1
        self.states = states[None] if single else states                       # (S, 4)
        self.cov_pred = np.asarray(cov_pred, dtype=float).reshape(-1, 4, 4)     # (S, 4, 4)
        self.prev_positions = np.asarray(prev_positions, dtype=float).reshape(len(self.states), -1, 2)
        self.prev_headings = np.asarray(prev_headings, dtype=float).reshape(len(self.states), -1)
        self.count, self.n = self.prev_headings.shape
        self.horizon = horizon
        self.objective = objective
        self.speed, self.step_length = model.speed, model.speed * model.dt
        self.a, self.q = model.transition, model.process_noise
        variances = model.measurement_variances if variances is None else variances
        self.w = 1.0 / np.asarray(variances, dtype=float)           # (2N,)
        given, means = means, [self.states]
        for _ in range(horizon - 1 if given is None else 0):
            means.append(np.sum(self.a * means[-1][:, None, :], axis=-1))   # A x per row, element-wise
        means = np.stack(means, axis=1)                              # (S, H, 4): x_1 = x-_k, x_{h+1} = A x_h
        if given is not None:
            means = np.asarray(given, dtype=float).reshape(len(self.states), horizon, 4)
        self.means = means
        self.mean_pos, self.mean_vel = means[..., :2], means[..., 2:]
        r0 = np.sqrt(np.sum(self.mean_pos ** 2, axis=-1, keepdims=True))
        self.e0 = self.mean_pos / r0                                 # transmitter-to-target unit vectors
        self.q0 = (self.mean_vel - np.sum(self.mean_vel * self.e0, axis=-1, keepdims=True) * self.e0) / r0
        self.weights = np.eye(horizon)[-1] if objective == "terminal" else np.ones(horizon)
        self.select = np.eye(4) if objective == "sum-full" else _E      # which block of P_h is scored (trace objectives)

    def _rows(self, rows, k):
        if rows is None:
            if self.count != 1:
                raise ValueError("a stacked HorizonProblem needs rows: the situation of each candidate plan")
            return np.zeros(k, dtype=int)
        return np.asarray(rows, dtype=int)

    def paths(self, turns, rows=None):
        rows = self._rows(rows, len(turns))
        psi = self.prev_headings[rows][:, :, None] + np.cumsum(turns, axis=2)        # (K, N, H)
        direction = np.stack([np.cos(psi), np.sin(psi)], axis=-1)                    # (K, N, H, 2)
        positions = self.prev_positions[rows][:, :, None, :] + self.step_length * np.cumsum(direction, axis=2)
        return psi, direction, positions

    def _score(self, post):
        """Per-step objective of the posteriors P_h (K, 4, 4) and its derivative dphi/dP_h (K, 4, 4)."""
        if self.objective != "max-eig":
            value = post[:, 0, 0] + post[:, 1, 1]
            if self.objective == "sum-full":
                value = value + post[:, 2, 2] + post[:, 3, 3]
            return value, self.select
        a, b, c = post[:, 0, 0], post[:, 0, 1], post[:, 1, 1]
        half = 0.5 * (a - c)
        root = np.sqrt(half * half + b * b)
        value = 0.5 * (a + c) + root
        # unit eigenvector of the largest eigenvalue of [[a, b], [b, c]]: angle phi with tan 2 phi = 2b / (a - c)
        phi = 0.5 * np.arctan2(b, half)
        v = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        d = np.zeros_like(post)
        d[:, :2, :2] = v[:, :, None] * v[:, None, :]
        return value, d

    def evaluate(self, turns, gradient: bool = False, rows=None):
        """Costs (K,) and, if ``gradient``, dJ/du (K, N, H) of plans ``turns`` (K, N, H) of situations ``rows`` (K,).

        Vectorised over the horizon where the steps do not depend on each other: the receiver
        geometry (``g_i = e0 + e_i``, ``q_i``) and the measurement information
        ``M_h = H_h^T W H_h`` of every step at once; only the covariance recursion
        ``P_h = (I + P-_h M_h)^-1 P-_h`` (one 4 x 4 inverse per step) and its adjoint loop over h.
        """
        turns = np.asarray(turns, dtype=float)
        k, n, horizon = turns.shape
        rows = self._rows(rows, k)
        _, direction, positions = self.paths(turns, rows)
        mean_pos, mean_vel = self.mean_pos[rows][:, None], self.mean_vel[rows][:, None]   # (K, 1, H, 2)
        d = mean_pos - positions                                                # (K, N, H, 2), target - receiver
        r = np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        e = d / r
        s = mean_vel - self.speed * direction                                   # target - receiver velocity
        se = np.sum(s * e, axis=-1, keepdims=True)
        ps = s - se * e                                                              # (I - e e^T) s
        g = self.e0[rows][:, None] + e                                                              # delay row [g, 0]
        q = self.q0[rows][:, None] + ps / r                                                         # Doppler row [q, g]
        wt, wf = self.w[:n, None, None], self.w[n:, None, None]                      # (N, 1, 1)
        wg_f = g * wf
        info = np.empty((k, horizon, 4, 4))
        info[:, :, :2, :2] = np.einsum("knha,knhb->khab", g * wt, g) + np.einsum("knha,knhb->khab", q * wf, q)
        info[:, :, :2, 2:] = np.einsum("knha,knhb->khab", q, wg_f)
        info[:, :, 2:, :2] = np.swapaxes(info[:, :, :2, 2:], -1, -2)
        info[:, :, 2:, 2:] = np.einsum("knha,knhb->khab", g, wg_f)
        cost = np.zeros(k)
        prior = self.cov_pred[rows]
        eye = np.eye(4)
        gains, posts, scores = [], [], []
        for h in range(horizon):
            t = np.linalg.inv(eye + prior @ info[:, h])                               # P_h = T_h P-_h
            post = t @ prior
            post = 0.5 * (post + np.swapaxes(post, -1, -2))
            value, d_value = self._score(post)
            cost = cost + self.weights[h] * value
            gains.append(t)
            posts.append(post)
            scores.append(d_value)
            if h + 1 < horizon:
                prior = self.a @ post @ self.a.T + self.q
        if not gradient:
            return cost, None
        # adjoint: G_h = dJ/dP_h; dJ/dM_h = -P_h G_h P_h; dJ/dP-_h = T_h^T G_h T_h; G_{h-1} += A^T dJ/dP-_h A
        d_info = np.empty((k, horizon, 4, 4))
        g_post = np.zeros((k, 4, 4))
        for h in reversed(range(horizon)):
            if self.weights[h]:
                g_post = g_post + self.weights[h] * scores[h]
            d_info[:, h] = -posts[h] @ g_post @ posts[h]
            g_post = self.a.T @ (np.swapaxes(gains[h], -1, -2) @ g_post @ gains[h]) @ self.a
        # dJ/dH_h = 2 W H_h dJ/dM_h, read as coefficients on the rows' parts:
        # phi = a.e + b.((I - e e^T) s) / r + const, a on g (delay row, Doppler velocity part), b on q
        m_pp, m_pv, m_vv = (d_info[:, None, :, i:i + 2, j:j + 2] for i, j in ((0, 0), (0, 2), (2, 2)))
        coef_a = 2.0 * wt * _apply(m_pp, g) + 2.0 * wf * (_apply(np.swapaxes(m_pv, -1, -2), q) + _apply(m_vv, g))
        coef_b = 2.0 * wf * (_apply(m_pp, q) + _apply(m_pv, g))
        ae = np.sum(coef_a * e, axis=-1, keepdims=True)
        be = np.sum(coef_b * e, axis=-1, keepdims=True)
        pb = coef_b - be * e
        # d phi / d d (target - receiver) and d phi / d s (relative velocity); receiver p = -d, u = -s
        d_d = (coef_a - ae * e) / r - (np.sum(coef_b * ps, axis=-1, keepdims=True) * e + se * pb + be * ps) / (r * r)
        d_s = pb / r
        perp = np.stack([-direction[..., 1], direction[..., 0]], axis=-1)           # dc(psi)/dpsi
        later = np.flip(np.cumsum(np.flip(-d_d, axis=2), axis=2), axis=2)            # dJ/dp_i,h' summed over h' >= h
        d_psi = np.sum((-self.speed * d_s + self.step_length * later) * perp, axis=-1)
        return cost, np.flip(np.cumsum(np.flip(d_psi, axis=2), axis=2), axis=2)


def _apply(mat, vec):
    """``mat @ vec`` for (K, 1, H, 2, 2) blocks and (K, N, H, 2) vectors."""
    return np.sum(mat * vec[..., None, :], axis=-1)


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
        self._prepared = None                             # (index, inputs, Decision) from plan_stacked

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
        prepared, self._prepared = self._prepared, None
        if prepared is not None and prepared[0] == step.index and active.size == step.headings.size and all(
                np.array_equal(a, b) for a, b in zip(prepared[1], (step.state, step.covariance, step.positions,
                                                                   step.headings))):
            return prepared[2]
        n_all = step.headings.size
        variances = self.model.measurement_variances
        sub_var = np.concatenate([variances[:n_all][active], variances[n_all:][active]])
        problem = HorizonProblem(step.state, step.covariance, step.positions[active], step.headings[active],
                                 self.model, self.horizon, self.objective, sub_var)
        key = tuple(active.tolist())
        turns, cost, evaluations = self.search(problem, [self.plan_turns.get(key)])
        self.plan_turns = {key: turns[0]}
        headings = step.headings.copy()
        headings[active] = wrap_angle(step.headings[active] + turns[0, :, 0])
        return Decision(headings, float(cost[0]), int(evaluations[0]))

    def plan_stacked(self, controllers, states, covariances, positions, headings, index: int) -> None:
        """Plan S situations at once, one per controller in ``controllers`` (each with its own plan memory),
        every UAV active; each controller's next ``plan`` of exactly these inputs returns its result.

        The search's arithmetic is row by row, so each situation's plan equals its own ``plan``
        bit for bit (``montecarlo.simulate_seeds`` calls this for its stack of seeds).
        """
        problem = HorizonProblem(states, covariances, positions, headings, self.model, self.horizon, self.objective)
        key = tuple(range(problem.n))
        turns, cost, evaluations = self.search(problem, [c.plan_turns.get(key) for c in controllers])
        for i, controller in enumerate(controllers):
            controller.plan_turns = {key: turns[i]}
            decision = Decision(wrap_angle(headings[i] + turns[i, :, 0]), float(cost[i]), int(evaluations[i]))
            inputs = tuple(np.array(a[i], dtype=float) for a in (states, covariances, positions, headings))
            controller._prepared = (int(index), inputs, decision)

    def search(self, problem: HorizonProblem, previous: list):
        """Best plans (S, N, H), their costs (S,) and evaluation counts (S,) of the S situations of
        ``problem``; ``previous[s]`` is situation s's last plan (N, H) or None."""
        count, n, horizon, c = problem.count, problem.n, self.horizon, self.model.turn_limit
        lattice = np.repeat(self.lattice(n)[:, :, None], horizon, axis=2)            # (L, N, H)
        warm = np.zeros((count, 1, n, horizon))
        has_warm = np.array([p is not None and p.shape == (n, horizon) for p in previous])
        for i in np.flatnonzero(has_warm):
            warm[i, 0] = np.concatenate([previous[i][:, 1:], previous[i][:, -1:]], axis=1)
        candidates = np.concatenate([warm, np.broadcast_to(lattice, (count,) + lattice.shape)], axis=1)
        per = candidates.shape[1]
        costs, _ = problem.evaluate(candidates.reshape(-1, n, horizon), rows=np.repeat(np.arange(count), per))
        costs = costs.reshape(count, per)
        costs[~has_warm, 0] = np.inf                                                  # no previous plan: no slot 0
        evaluations = per - 1 + has_warm.astype(int)
        starts = min(self.starts, len(lattice))
        chosen = np.argsort(costs, axis=1, kind="stable")[:, :starts]
        missing = has_warm & ~np.any(chosen == 0, axis=1)
        chosen[missing, -1] = 0                                                       # the shifted plan always refined
        x = candidates[np.arange(count)[:, None], chosen].reshape(-1, n, horizon)     # (S * starts, N, H)
        owner = np.repeat(np.arange(count), starts)
        cost, grad = problem.evaluate(x, gradient=True, rows=owner)
        evaluations = evaluations + starts
        ladder = 0.5 ** np.arange(self.max_backtracks + 1)
        active = np.ones(len(x), dtype=bool)
        for _ in range(self.iterations):
            steepest = np.max(np.where(held_at_limit(x, grad, c), 0.0, np.abs(grad)), axis=(1, 2))
            active &= np.isfinite(steepest) & (steepest > 0.0)
            if not active.any():
                break
            idx = np.flatnonzero(active)
            direction = grad[idx] * (2.0 * c / steepest[idx])[:, None, None]
            trials = np.clip(x[idx, None] - ladder[None, :, None, None] * direction[:, None], -c, c)   # (A, L, N, H)
            decrease = np.sum((x[idx, None] - trials) * grad[idx, None], axis=(2, 3))
            trial_cost, _ = problem.evaluate(trials.reshape(-1, n, horizon), rows=np.repeat(owner[idx], len(ladder)))
            trial_cost = trial_cost.reshape(len(idx), len(ladder))
            evaluations = evaluations + len(ladder) * np.bincount(owner[idx], minlength=count)
            ok = (decrease > 0.0) & (trial_cost <= cost[idx, None] - ARMIJO * decrease)
            moved = ok.any(axis=1)
            first = np.argmax(ok, axis=1)
            new = trials[np.arange(len(idx)), first]
            step_size = np.max(np.abs(new - x[idx]), axis=(1, 2))
            active[idx[~moved | (step_size < self.tolerance)]] = False
            x[idx[moved]] = new[moved]
            cost[idx[moved]] = trial_cost[np.flatnonzero(moved), first[moved]]
            still = np.flatnonzero(active)
            if still.size:
                _, grad_still = problem.evaluate(x[still], gradient=True, rows=owner[still])
                grad[still] = grad_still
                evaluations = evaluations + np.bincount(owner[still], minlength=count)
        best = np.argmin(cost.reshape(count, starts), axis=1)
        pick = np.arange(count) * starts + best
        return x[pick].copy(), cost[pick], evaluations
