"""Heading objectives of one control step and their analytic gradients, for a stack of problems.

At step k the base holds ``x-_k, P-_k`` and the receivers' previous positions;
candidate headings ``Psi`` put receiver i at ``p_i(psi_i) = p_i,k-1 + V dt c(psi_i)``
moving at ``V c(psi_i)``; ``H(Psi)`` is the Jacobian there, at ``x-_k``. With
``W = R^-1`` (diagonal) and the posterior information ``B = P-^-1 + H^T W H`` (4 x 4):

* OSA (paper eq. 19-20): ``J = tr(A B^-1 A^T) + tr Q``;
  ``dJ/dpsi_i = -tr(Z dB_i)`` with ``Z = B^-1 A^T A B^-1``.
* MEM (paper eq. 30), as a cost to minimise: ``J = -log det(H P- H^T + R)``.
  By the determinant lemma ``det(H P- H^T + R) = det R det P- det B``, so
  ``J = -log det B - log det P- - log det R`` exactly, and ``dJ/dpsi_i = -tr(B^-1 dB_i)``.

``dB_i = dH_i^T W H + H^T W dH_i``, and ``dH_i`` is non-zero only in rows i (delay)
and N+i (Doppler), so ``tr(Z dB_i) = 2 sum_{a in {i, N+i}} w_a dh_a^T Z h_a``.

A :class:`StepProblem` holds S problems at once (one per Monte-Carlo seed; S = 1 for the
base station's one filter) and evaluates K candidate heading sets of each, shape (S, K, N).
Everything is element-wise numpy over the (S, K) axes, in one fixed order of operations per
element, so a problem's numbers do not depend on S, K or its place in the stack. B is kept
as its upper triangle (10 entries, ``_UPPER`` order) and both objectives come from one
Cholesky kernel (``_cholesky``, ``_inverse``: ``B = L L^T``, ``B^-1 = L^-T L^-1``,
``log det B = 2 sum log L_jj``), which agrees to rounding with the textbook forms
(tests/core/test_derivatives.py). Logarithms are ``math.log`` per element: numpy's SIMD
``log`` rounds differently from it and depends on where an element sits in the array.
"""

from __future__ import annotations

import copy
import math

import numpy as np


_UPPER = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))
# B's entry e of one UAV: (w1_e x_e) y_e [+ (w_f u_e) v_e for the entries with a delay part], where
# x, y, u, v index that UAV's (g_x, g_y, q_x, q_y): the delay row is (g, 0, 0), the Doppler row (q, g)
_X = np.array([0, 0, 2, 2, 1, 3, 3, 0, 0, 1])
_Y = np.array([0, 1, 0, 1, 1, 0, 1, 0, 1, 1])
_DELAY = np.array([True, True, False, False, True, False, False, False, False, False])
_TWO = np.flatnonzero(_DELAY)
_U = np.array([2, 2, 3])
_V = np.array([2, 3, 3])


def _cholesky(b):
    """Lower Cholesky factor ``(l00, l10, l20, l30, l11, l21, l31, l22, l32, l33)`` of SPD 4 x 4s given
    by their upper triangles ``b`` (10 arrays, or a (10, ...) array), element-wise."""
    b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = b
    sqrt = np.sqrt
    l00 = sqrt(b00)
    l10 = b01 / l00
    l20 = b02 / l00
    l30 = b03 / l00
    l11 = sqrt(b11 - l10 * l10)
    l21 = (b12 - l20 * l10) / l11
    l31 = (b13 - l30 * l10) / l11
    l22 = sqrt(b22 - l20 * l20 - l21 * l21)
    l32 = (b23 - l30 * l20 - l31 * l21) / l22
    l33 = sqrt(b33 - l30 * l30 - l31 * l31 - l32 * l32)
    return l00, l10, l20, l30, l11, l21, l31, l22, l32, l33


def _inverse(factor) -> np.ndarray:
    """Upper triangle of ``B^-1 = L^-T L^-1`` (stacked on axis 0, ``_UPPER`` order) from ``_cholesky``."""
    l00, l10, l20, l30, l11, l21, l31, l22, l32, l33 = factor
    m00 = 1.0 / l00
    m11 = 1.0 / l11
    m22 = 1.0 / l22
    m33 = 1.0 / l33
    m10 = -l10 * m00 * m11
    m21 = -l21 * m11 * m22
    m20 = -(l20 * m00 + l21 * m10) * m22
    m32 = -l32 * m22 * m33
    m31 = -(l31 * m11 + l32 * m21) * m33
    m30 = -(l30 * m00 + l31 * m10 + l32 * m20) * m33
    inv = np.empty((10,) + np.shape(m33))
    add, mul = np.add, np.multiply
    add(m00 * m00 + m10 * m10 + m20 * m20, m30 * m30, out=inv[0])
    add(m11 * m10 + m21 * m20, m31 * m30, out=inv[1])
    add(m22 * m20, m32 * m30, out=inv[2])
    mul(m33, m30, out=inv[3])
    add(m11 * m11 + m21 * m21, m31 * m31, out=inv[4])
    add(m22 * m21, m32 * m31, out=inv[5])
    mul(m33, m31, out=inv[6])
    add(m22 * m22, m32 * m32, out=inv[7])
    mul(m33, m32, out=inv[8])
    mul(m33, m33, out=inv[9])
    return inv


def _log(x: np.ndarray) -> np.ndarray:
    """``math.log`` of every element (NaN where it is undefined)."""
    flat = x.ravel().tolist()
    log = math.log
    try:
        out = list(map(log, flat))
    except ValueError:
        out = [log(v) if v > 0.0 else (-math.inf if v == 0.0 else math.nan) for v in flat]
    return np.array(out).reshape(x.shape)


_ENTRY = np.empty((4, 4), dtype=int)
for _e, (_i, _j) in enumerate(_UPPER):
    _ENTRY[_i, _j] = _ENTRY[_j, _i] = _e


_MIRROR = np.array([4 * min(i, j) + max(i, j) for i in range(4) for j in range(4)])


def _upper_mirrored(a: np.ndarray) -> np.ndarray:
    """(..., 4, 4) with the upper triangle of ``a`` mirrored below it (a rounded product is not exactly symmetric)."""
    return a.reshape(a.shape[:-2] + (16,))[..., _MIRROR].reshape(a.shape)


def _full(upper: np.ndarray) -> np.ndarray:
    """Symmetric (..., 4, 4) from an upper triangle stacked on axis 0."""
    gathered = upper[_ENTRY]
    return np.ascontiguousarray(gathered.transpose(tuple(range(2, gathered.ndim)) + (0, 1)))


def _sequential_sum(terms):
    """``terms[0] + terms[1] + ...`` in that order (numpy's reductions may pair them differently)."""
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


_MODEL_CACHE: dict = {}


def _model_constants(kind, speed, dt, variances, transition, process_noise) -> dict:
    """Step-independent constants of a problem, cached by the model's values (a few bytes to hash)."""
    variances = np.asarray(variances, dtype=float)
    transition = np.asarray(transition, dtype=float)
    process_noise = np.asarray(process_noise, dtype=float)
    key = (kind, speed, dt, variances.tobytes(), transition.tobytes(), process_noise.tobytes())
    found = _MODEL_CACHE.get(key)
    if found is not None:
        return found
    n = variances.size // 2
    weights = 1.0 / variances
    ata = transition.T @ transition
    w_delay, w_doppler = weights[:n], weights[n:]
    model = {
        "variances": variances, "weights": weights, "q_trace": float(np.trace(process_noise)),
        "step_length": speed * dt, "w_delay": w_delay, "w_doppler": w_doppler,
        # per entry of B's upper triangle, each UAV's weight of its first product, (10, 1, 1, N)
        "w_first": np.where(_DELAY[:, None], w_delay[None, :], w_doppler[None, :])[:, None, None, :],
        "ata": ata,
        # tr(B^-1 A^T A) over the upper triangle: off-diagonal entries count twice; (entry, weight)
        # of the non-zero weights (a zero weight adds an exact 0 to the sum of finite entries)
        "ata_weights": tuple((e, float(ata[i, j]) * (1.0 if i == j else 2.0)) for e, (i, j) in enumerate(_UPPER)
                             if ata[i, j] != 0.0),
        "log_det_r": float(np.sum(np.log(variances))),
    }
    if len(_MODEL_CACHE) > 64:
        _MODEL_CACHE.clear()
    _MODEL_CACHE[key] = model
    return model


class Evaluation:
    """Costs of K candidate heading sets of each of S problems, with what their gradients need."""

    def __init__(self, problem, geometry, information, cost, extra):
        self.problem = problem
        self.geometry = geometry          # (14, S, K, N): c, s, 1/r, e, s-vector, s.e, q_i, g, q
        self.information = information    # (10, S, K)
        self.cost = cost                  # (S, K)
        self.extra = extra                # objective-specific: (10, S, K), or 10 arrays (S, K)

    def gradient(self, pick=None) -> np.ndarray:
        """Gradients (S, N) at candidate ``pick[s]`` of each problem s (default: all of them, (S, K, N))."""
        if pick is None:
            return self.problem._gradient(self.geometry, self.problem._z(np.asarray(self.extra)))
        rows = np.arange(self.cost.shape[0])
        geometry = self.geometry[:, rows, pick][:, :, None, :]
        z = self.problem._z(np.asarray(self.extra)[:, rows, pick][:, :, None])
        return self.problem._gradient(geometry, z)[:, 0, :]


class StepProblem:
    """The objective of one step for S stacked problems, as a function of their N headings.

    ``state_pred`` (S, 4), ``cov_pred`` (S, 4, 4), ``prev_positions`` (S, N, 2); or (4,),
    (4, 4), (N, 2) for one problem (S = 1, with the one-problem helpers ``cost``,
    ``cost_one``, ``cost_and_gradient``, ``grid_costs``, ``information``).
    """

    kind = ""

    def __init__(self, state_pred, cov_pred, prev_positions, speed, dt, measurement_variances,
                 transition, process_noise):
        state = np.asarray(state_pred, dtype=float)
        self.stacked = state.ndim == 2
        states = state.reshape(-1, 4)
        covs = np.asarray(cov_pred, dtype=float).reshape(-1, 4, 4)
        positions = np.asarray(prev_positions, dtype=float)
        if not self.stacked:
            positions = positions[None]
        self.count, self.n = positions.shape[:2]
        self.speed = float(speed)
        self.dt = float(dt)
        self.transition = transition
        # constants of the model (same every step): computed once per distinct model
        self.__dict__.update(_model_constants(self.kind, self.speed, self.dt, measurement_variances,
                                              transition, process_noise))
        # target-only geometry, fixed for the step: e0 = p / |p|, q0 = (v - (v.e0) e0) / |p|
        x, y, vx, vy = states.T
        r0 = np.array([math.hypot(a, b) for a, b in states[:, :2].tolist()])
        e0x, e0y = x / r0, y / r0
        ve = vx * e0x + vy * e0y
        q0x, q0y = (vx - ve * e0x) / r0, (vy - ve * e0y) / r0
        column = (slice(None), None, None)                     # (S,) -> (S, 1, 1) against (S, K, N)
        self._target = tuple(a[column] for a in (e0x, e0y, q0x, q0y, vx, vy))
        d0 = states[:, None, :2] - positions                      # p - p_prev, (S, N, 2)
        self._d0 = (d0[:, None, :, 0], d0[:, None, :, 1])
        info = np.linalg.inv(covs)
        info = 0.5 * (info + np.swapaxes(info, 1, 2))             # (S, 4, 4)
        self._info = np.stack([info[:, i, j] for i, j in _UPPER])[:, :, None]   # (10, S, 1)
        # as given: (S, ...) for a stack, without the S axis for one problem
        self.state, self.cov, self.prev_positions, self.info_pred = (
            (states, covs, positions, info) if self.stacked else (states[0], covs[0], positions[0], info[0]))
        self._setup()

    def _setup(self):
        pass

    # --- the kernel -------------------------------------------------------------------------
    def _geometry(self, headings) -> np.ndarray:
        """Receiver-dependent parts of H for headings (S, K, N): ``g = e0 + e_i``, ``q = q0 + q_i`` and
        the intermediates of the gradient, stacked (14, S, K, N) (see ``Evaluation.geometry``)."""
        e0x, e0y, q0x, q0y, vx, vy = self._target
        d0x, d0y = self._d0
        step, speed = self.step_length, self.speed
        out = np.empty((14,) + np.broadcast_shapes(headings.shape, d0x.shape))
        c, s, ir, ex, ey, sx, sy, se, qix, qiy, gx, gy, qx, qy = out
        np.cos(headings, out=c)
        np.sin(headings, out=s)
        dx = d0x - step * c
        dy = d0y - step * s
        np.divide(1.0, np.sqrt(dx * dx + dy * dy), out=ir)
        np.multiply(dx, ir, out=ex)
        np.multiply(dy, ir, out=ey)
        np.subtract(vx, speed * c, out=sx)
        np.subtract(vy, speed * s, out=sy)
        np.add(sx * ex, sy * ey, out=se)
        np.multiply(sx - se * ex, ir, out=qix)
        np.multiply(sy - se * ey, ir, out=qiy)
        np.add(e0x, ex, out=gx)
        np.add(e0y, ey, out=gy)
        np.add(q0x, qix, out=qx)
        np.add(q0y, qiy, out=qy)
        return out

    def _information_of(self, geometry) -> np.ndarray:
        """Upper triangle of B (10, S, K) from each UAV's terms, added in UAV order."""
        rows = geometry[10:]                                         # g_x, g_y, q_x, q_y: (4, S, K, N)
        terms = (self.w_first * rows[_X]) * rows[_Y]                 # (10, S, K, N)
        terms[_TWO] = terms[_TWO] + (self.w_doppler * rows[_U]) * rows[_V]
        # self._info + terms[..., 0] + terms[..., 1] + ... in that order, as one accumulation
        info = np.broadcast_to(self._info[..., None], terms.shape[:-1] + (1,))
        return np.add.accumulate(np.concatenate([info, terms], axis=-1), axis=-1)[..., -1]

    def evaluate(self, headings) -> Evaluation:
        """Costs of candidate headings (S, K, N) (``.cost``, (S, K)) and their gradients on request."""
        geometry = self._geometry(np.asarray(headings, dtype=float))
        b = self._information_of(geometry)
        cost, extra = self._cost_of(b)
        return Evaluation(self, geometry, b, cost, extra)

    def costs(self, headings) -> np.ndarray:
        """Costs (S, K) of candidate headings (S, K, N)."""
        return self.evaluate(headings).cost

    def grid_information(self, previous, axis_offsets) -> np.ndarray:
        """B's upper triangle (10, S, g^N) on each problem's full product grid ``previous + (a_0, .., a_{N-1})``,
        each ``a_i`` from ``axis_offsets`` (g,), flat in ``meshgrid(..., indexing="ij")`` order (UAV 0 slowest).

        Each UAV's term of B depends on its own heading only: computed once per axis value,
        then added in UAV order as in ``evaluate``, so each entry equals ``evaluate``'s there.
        """
        axis_offsets = np.asarray(axis_offsets, dtype=float)
        n, m = self.n, axis_offsets.size
        previous = np.asarray(previous, dtype=float).reshape(self.count, n)
        geometry = self._geometry(previous[:, None, :] + axis_offsets[None, :, None])   # (14, S, g, N)
        rows = geometry[10:]
        terms = (self.w_first * rows[_X]) * rows[_Y]
        terms[_TWO] = terms[_TWO] + (self.w_doppler * rows[_U]) * rows[_V]
        total = self._info.reshape((10, self.count) + (1,) * n)
        for i in range(n):
            shape = [10, self.count] + [1] * n
            shape[2 + i] = m
            total = total + terms[..., i].reshape(shape)
        return total.reshape(10, self.count, -1)

    def grid_best(self, previous, axis_offsets, block: int = 8192) -> np.ndarray:
        """Index (S,) of each problem's best point of its full grid (``grid_information``'s order),
        a few problems at a time (about ``block`` grid points: the arrays stay in cache)."""
        previous = np.asarray(previous, dtype=float).reshape(self.count, self.n)
        size = max(1, block // np.asarray(axis_offsets).size ** self.n)
        return np.concatenate([np.argmin(part._rank_of(part.grid_information(previous[rows], axis_offsets)), axis=1)
                               for part, rows in self._parts(size)])

    def _parts(self, size: int):
        """``(problem, rows)`` for consecutive runs of at most ``size`` of the stacked problems."""
        if self.count <= size:
            yield self, slice(None)
            return
        for start in range(0, self.count, size):
            rows = slice(start, start + size)
            yield self.subset(rows), rows

    def subset(self, rows) -> "StepProblem":
        """The stack of the problems ``rows`` (a slice, indices or a boolean mask) of this one."""
        part = copy.copy(self)
        part._target = tuple(a[rows] for a in self._target)
        part._d0 = tuple(a[rows] for a in self._d0)
        part._info = self._info[:, rows]
        part.count = part._info.shape[1]
        part.stacked = True
        self._subset_more(part, rows)
        return part

    def _subset_more(self, part, rows):
        """Per-problem attributes of a subclass, for ``subset``."""

    # --- objective-specific -----------------------------------------------------------------
    def _cost_of(self, b):
        """Costs (S, K) from B's upper triangle and what ``_z`` needs."""
        raise NotImplementedError

    def _rank_of(self, b):
        """A score ordered as the cost (for the grid's argmin); the cost itself by default."""
        return self._cost_of(b)[0]

    def _z(self, extra) -> np.ndarray:
        """Z in ``dJ = -tr(Z dB)``, (S, K, 4, 4)."""
        raise NotImplementedError

    def _gradient(self, geometry, z) -> np.ndarray:
        """``dJ/dpsi_i = -2 sum_a w_a dh_a^T Z h_a`` (S, K, N), with ``dh`` from
        ``d' = -dp_i/dpsi = V dt (s, -c)``, ``s' = -du_i/dpsi = V (s, -c)``: ``r' = e.d'``,
        ``e' = (d' - e r')/r``, ``q_i' = (s' - (s'.e + s.e') e - (s.e) e')/r - q_i r'/r``."""
        c, s, ir, ex, ey, sx, sy, se, qix, qiy, gx, gy, qx, qy = geometry
        z = np.moveaxis(z, (-2, -1), (0, 1))[..., None]           # Z[a][b]: (S, K, 1)
        step, speed = self.step_length, self.speed
        ddx = step * s
        ddy = -step * c
        dsx = speed * s
        dsy = -speed * c
        dr = ex * ddx + ey * ddy
        dex = (ddx - ex * dr) * ir
        dey = (ddy - ey * dr) * ir
        dse = dsx * ex + dsy * ey + sx * dex + sy * dey
        dr_r = dr * ir
        dqx = (dsx - dse * ex - se * dex) * ir - qix * dr_r
        dqy = (dsy - dse * ey - se * dey) * ir - qiy * dr_r
        # delay row h = (gx, gy, 0, 0), Doppler row h = (qx, qy, gx, gy)
        delay = dex * (z[0, 0] * gx + z[0, 1] * gy) + dey * (z[0, 1] * gx + z[1, 1] * gy)
        zh = z[:, 0] * qx + z[:, 1] * qy + z[:, 2] * gx + z[:, 3] * gy       # Z h, (4, S, K, N)
        doppler = dqx * zh[0] + dqy * zh[1] + dex * zh[2] + dey * zh[3]
        return -2.0 * (self.w_delay * delay + self.w_doppler * doppler)

    # --- one problem (S = 1) ------------------------------------------------------------------
    def _one(self):
        if self.count != 1:
            raise ValueError(f"this helper is for one problem, the stack holds {self.count}")

    def cost(self, headings) -> np.ndarray:
        """Costs of candidate heading sets ``headings`` (..., N) of the one problem."""
        self._one()
        headings = np.asarray(headings, dtype=float)
        return self.costs(headings.reshape(1, -1, self.n))[0].reshape(headings.shape[:-1])

    def cost_one(self, headings) -> float:
        """Cost of one heading set (N,)."""
        return float(self.cost(np.asarray(headings, dtype=float)[None])[0])

    def cost_and_gradient(self, headings) -> tuple[float, np.ndarray]:
        """Cost and gradient (N,) at one heading set (N,)."""
        self._one()
        evaluation = self.evaluate(np.asarray(headings, dtype=float).reshape(1, 1, self.n))
        return float(evaluation.cost[0, 0]), evaluation.gradient()[0, 0]

    def information(self, headings) -> np.ndarray:
        """``B = P-^-1 + H^T W H`` for headings (..., N) of the one problem; shape (..., 4, 4)."""
        self._one()
        headings = np.asarray(headings, dtype=float)
        b = self._information_of(self._geometry(headings.reshape(1, -1, self.n)))
        return _full(b[:, 0]).reshape(headings.shape[:-1] + (4, 4))

    def grid_costs(self, previous, axis_offsets) -> np.ndarray:
        """Costs on the one problem's full product grid (flat, UAV 0 slowest), shape (g^N,)."""
        self._one()
        return self._cost_of(self.grid_information(previous, axis_offsets))[0][0]


class OneStepAheadProblem(StepProblem):
    """OSA: minimise tr(P-_{k+1}) = tr(A B^-1 A^T) + tr Q."""

    kind = "osa"

    def _cost_of(self, b):
        inverse = _inverse(_cholesky(b))
        return _sequential_sum([w * inverse[e] for e, w in self.ata_weights]) + self.q_trace, inverse

    def _z(self, extra):
        b_inv = _full(extra)
        return _upper_mirrored(b_inv @ self.ata @ b_inv)        # Z = B^-1 A^T A B^-1


class EntropyProblem(StepProblem):
    """MEM: maximise log det(H P- H^T + R) = log det B + log det P- + log det R."""

    kind = "mem"

    def _setup(self):
        # log det P- = -log det P-^-1, from the Cholesky diagonal of the information
        self.log_offset = (-self._log_det(self._info) + self.log_det_r)[:, 0]   # (S,)

    def _subset_more(self, part, rows):
        part.log_offset = self.log_offset[rows]

    @staticmethod
    def _diagonal_product(factor):
        return factor[0] * factor[4] * factor[7] * factor[9]

    def _log_det(self, b):
        return 2.0 * _log(self._diagonal_product(_cholesky(b)))

    def _cost_of(self, b):
        factor = _cholesky(b)
        return -2.0 * _log(self._diagonal_product(factor)) - self.log_offset[:, None], factor

    def _rank_of(self, b):
        # -log det B falls as det B = (l00 l11 l22 l33)^2 grows (no logarithms on the whole grid)
        return -self._diagonal_product(_cholesky(b))

    def _z(self, extra):
        return _full(_inverse(extra))                            # B^-1

    def innovation_covariance(self, headings) -> np.ndarray:
        """``S = H P- H^T + R`` for headings (N,) of the one problem (the textbook form, for checks)."""
        from . import bistatic
        from .uav import candidate_receivers

        self._one()
        pos, vel, _, _ = candidate_receivers(self.prev_positions, np.asarray(headings, dtype=float),
                                             self.speed, self.dt)
        h = bistatic.jacobian(self.state, pos, vel)
        return h @ self.cov @ h.T + np.diag(self.variances)


PROBLEMS = {"osa": OneStepAheadProblem, "mem": EntropyProblem}
