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

from . import bistatic
from .uav import candidate_receivers

_UPPER = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))
# B's entry e of one UAV: (w1_e x_e) y_e [+ (w_f u_e) v_e for the entries with a delay part], where
# x, y, u, v index that UAV's (g_x, g_y, q_x, q_y): the delay row is (g, 0, 0), the Doppler row (q, g).
# The 13 products are taken in one call: rows _X (then _U) times rows _Y (then _V).
_X = np.array([0, 0, 2, 2, 1, 3, 3, 0, 0, 1])
_Y = np.array([0, 1, 0, 1, 1, 0, 1, 0, 1, 1])
_DELAY = np.array([True, True, False, False, True, False, False, False, False, False])
_U = np.array([2, 2, 3])
_V = np.array([2, 3, 3])
_XU = np.concatenate([_X, _U])
_YV = np.concatenate([_Y, _V])
#: the largest per-UAV term array (10 x S x K entries) ``_information_of`` sums with one accumulate
_ACCUMULATE_MAX = 4096


def _cholesky(b) -> np.ndarray:
    """Lower Cholesky factor ``(l00, l10, l20, l30, l11, l21, l31, l22, l32, l33)``, stacked on axis 0,
    of SPD 4 x 4s given by their upper triangles ``b`` (10 arrays, or a (10, ...) array), element-wise."""
    b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = b
    out = np.empty((10,) + np.shape(b00))
    l00, l10, l20, l30, l11, l21, l31, l22, l32, l33 = out
    sqrt, divide = np.sqrt, np.divide
    sqrt(b00, out=l00)
    divide(b01, l00, out=l10)
    divide(b02, l00, out=l20)
    divide(b03, l00, out=l30)
    sqrt(b11 - l10 * l10, out=l11)
    divide(b12 - l20 * l10, l11, out=l21)
    divide(b13 - l30 * l10, l11, out=l31)
    sqrt(b22 - l20 * l20 - l21 * l21, out=l22)
    divide(b23 - l30 * l20 - l31 * l21, l22, out=l32)
    sqrt(b33 - l30 * l30 - l31 * l31 - l32 * l32, out=l33)
    return out


# B^-1 = M^T M with M = L^-1 (lower): entry (i, j) = sum_{k >= max(i, j)} m_ki m_kj, the terms in k order;
# _M[k, i] is m_ki's place in the factor's order
_M = {(0, 0): 0, (1, 0): 1, (2, 0): 2, (3, 0): 3, (1, 1): 4, (2, 1): 5, (3, 1): 6, (2, 2): 7, (3, 2): 8, (3, 3): 9}
_TERMS = tuple(tuple((_M[k, i], _M[k, j]) for k in range(max(i, j), 4)) for i, j in _UPPER)
_ALL_ENTRIES = tuple(range(10))


def _inverse_factor(factor) -> np.ndarray:
    """``M = L^-1`` (lower, in the factor's order ``(m00, m10, .., m33)``), stacked on axis 0, from
    ``_cholesky``, column by column from the diagonal."""
    l00, l10, l20, l30, l11, l21, l31, l22, l32, l33 = factor
    out = np.empty((10,) + np.shape(l00))
    m00, m10, m20, m30, m11, m21, m31, m22, m32, m33 = out
    divide, mul = np.divide, np.multiply
    divide(1.0, l00, out=m00)
    divide(1.0, l11, out=m11)
    divide(1.0, l22, out=m22)
    divide(1.0, l33, out=m33)
    mul(-l10 * m00, m11, out=m10)
    mul(-l21 * m11, m22, out=m21)
    mul(-(l20 * m00 + l21 * m10), m22, out=m20)
    mul(-l32 * m22, m33, out=m32)
    mul(-(l31 * m11 + l32 * m21), m33, out=m31)
    mul(-(l30 * m00 + l31 * m10 + l32 * m20), m33, out=m30)
    return out


_GRAM_PLANS: dict = {}


def _gram_plan(entries: tuple):
    """``_gram``'s plan for ``entries``: the entries ordered by their number of terms, most first, so that
    the t-th terms of all of them are a leading run; every term's two factors (rows of M), run by run;
    the runs' lengths; and where each entry asked for sits in that order."""
    plan = _GRAM_PLANS.get(entries)
    if plan is None:
        by_terms = sorted(entries, key=lambda e: -len(_TERMS[e]))          # stable
        pairs = [_TERMS[e][t] for t in range(4) for e in by_terms if len(_TERMS[e]) > t]
        runs = [n for n in (sum(len(_TERMS[e]) > t for e in by_terms) for t in range(4)) if n]
        plan = _GRAM_PLANS[entries] = (np.array([a for a, _ in pairs]), np.array([b for _, b in pairs]), runs,
                                       np.array([by_terms.index(e) for e in entries]))
    return plan


def _gram(m, entries: tuple = _ALL_ENTRIES) -> np.ndarray:
    """Entries ``entries`` (default: all, in ``_UPPER`` order) of the upper triangle of ``B^-1 = M^T M``,
    stacked on axis 0, from ``_inverse_factor``: ``sum_{k >= max(i, j)} m_ki m_kj`` in k order, every
    product in one call and the k-th terms of all entries in one addition."""
    left, right, runs, order = _gram_plan(entries)
    products = m.take(left, axis=0) * m.take(right, axis=0)        # (methods: no Python wrapper)
    total = products[:runs[0]]
    start = runs[0]
    for run in runs[1:]:
        np.add(total[:run], products[start:start + run], out=total[:run])
        start += run
    return total.take(order, axis=0)


def _inverse(factor, entries: tuple = _ALL_ENTRIES) -> np.ndarray:
    """Entries ``entries`` of the upper triangle of ``B^-1`` (see ``_gram``) from ``_cholesky``."""
    return _gram(_inverse_factor(factor), entries)


def _log(x: np.ndarray) -> np.ndarray:
    """``math.log`` of every element (NaN where it is undefined)."""
    flat = x.ravel().tolist()
    log = math.log
    try:
        return np.fromiter(map(log, flat), dtype=float, count=len(flat)).reshape(x.shape)
    except ValueError:
        out = [log(v) if v > 0.0 else (-math.inf if v == 0.0 else math.nan) for v in flat]
    return np.array(out).reshape(x.shape)


_ENTRY = np.empty((4, 4), dtype=int)
for _e, (_i, _j) in enumerate(_UPPER):
    _ENTRY[_i, _j] = _ENTRY[_j, _i] = _e


_MIRROR = np.array([4 * min(i, j) + max(i, j) for i in range(4) for j in range(4)])


def _full(upper: np.ndarray) -> np.ndarray:
    """Symmetric (..., 4, 4) from an upper triangle stacked on axis 0."""
    gathered = upper[_ENTRY]
    return np.ascontiguousarray(gathered.transpose(tuple(range(2, gathered.ndim)) + (0, 1)))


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
        # (V dt, -V dt) and (V, -V) against (s, c) for d' and s' in the gradient, (2, 1, 1, 1)
        "_step_pair": np.array([speed * dt, -(speed * dt)])[:, None, None, None],
        "_speed_pair": np.array([speed, -speed])[:, None, None, None],
        # each UAV's weight of the 13 products of B's terms (``_XU``, ``_YV``), (13, N, 1, 1)
        "w_products": np.concatenate([np.where(_DELAY[:, None], w_delay[None, :], w_doppler[None, :]),
                                      np.broadcast_to(w_doppler, (_U.size, n))])[:, :, None, None],
        # each UAV's delay and Doppler weights against (N, S, K)
        "_w_delay": w_delay[:, None, None], "_w_doppler": w_doppler[:, None, None],
        "ata": ata,
        # tr(B^-1 A^T A) over the upper triangle: off-diagonal entries count twice; the entries and
        # weights of the non-zero weights (a zero weight adds an exact 0 to the sum of finite entries)
        "ata_entries": tuple(e for e, (i, j) in enumerate(_UPPER) if ata[i, j] != 0.0),
        "ata_values": np.array([float(ata[i, j]) * (1.0 if i == j else 2.0) for i, j in _UPPER
                                if ata[i, j] != 0.0])[:, None, None],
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
        self.geometry = geometry          # (14, N, S, K): c, s, 1/r, s-vector, s.e, e, q_i, g, q
        self.information = information    # (10, S, K)
        self.cost = cost                  # (S, K)
        self.extra = extra                # what ``_z`` needs (OSA: L^-1, MEM: L; (10, S, K))

    def gradient(self, pick=None) -> np.ndarray:
        """Gradients (S, N) at candidate ``pick[s]`` of each problem s (default: all of them, (S, K, N))."""
        if pick is None:
            return self.problem._gradient(self.geometry, self.problem._z(self.extra))
        rows = np.arange(self.cost.shape[0])
        geometry = self.geometry[:, :, rows, pick][..., None]
        z = self.problem._z(self.extra[:, rows, pick][:, :, None])
        return self.problem._gradient(geometry, z)[:, 0, :]


class StepProblem:
    """The objective of one step for S stacked problems, as a function of their N headings.

    ``state_pred`` (S, 4), ``cov_pred`` (S, 4, 4), ``prev_positions`` (S, N, 2); or (4,),
    (4, 4), (N, 2) for one problem (S = 1, with the one-problem helpers ``cost``,
    ``cost_one``, ``cost_and_gradient``, ``grid_costs``, ``information``).
    The per-problem inputs of the kernel sit in one array (``_block``, (18, N, S)), so that
    ``subset`` is one indexing call: e0, q0, v (rows 0-5, the same for every UAV), ``p - p_prev``
    (6-7) and the upper triangle of ``P-^-1`` (8-17). Inside, the arrays are (..., N, S, K): the
    candidates are the innermost axis, so that the per-problem and per-UAV inputs broadcast along it
    (an innermost UAV axis of length N would make numpy loop in runs of N).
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
        count, self.n = positions.shape[:2]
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
        info = np.linalg.inv(covs)
        info = 0.5 * (info + np.swapaxes(info, 1, 2))             # (S, 4, 4)
        block = np.empty((18, self.n, count))
        block[0:6] = np.stack([e0x, e0y, q0x, q0y, vx, vy])[:, None, :]
        block[6:8] = (states[:, None, :2] - positions).transpose(2, 1, 0)      # p - p_prev
        block[8:18] = np.stack([info[:, i, j] for i, j in _UPPER])[:, None, :]
        self._use_block(block)
        # as given: (S, ...) for a stack, without the S axis for one problem
        self.state, self.cov, self.prev_positions, self.info_pred = (
            (states, covs, positions, info) if self.stacked else (states[0], covs[0], positions[0], info[0]))
        self._setup()

    def _use_block(self, block):
        """Views of the per-problem inputs, shaped against (S, K, N)."""
        self._block = block
        self.count = block.shape[2]
        self._target = block[0:4, :1, :, None]      # e0x, e0y, q0x, q0y: (4, 1, S, 1)
        self._velocity = block[4:6, :1, :, None]    # vx, vy
        self._d0 = block[6:8, :, :, None]           # (2, N, S, 1)
        self._info = block[8:18, 0, :, None]        # (10, S, 1)

    def _setup(self):
        pass

    # --- the kernel -------------------------------------------------------------------------
    def _geometry(self, headings) -> np.ndarray:
        """Receiver-dependent parts of H for headings (S, K, N): ``g = e0 + e_i``, ``q = q0 + q_i`` and
        the intermediates of the gradient, stacked (14, N, S, K) (see ``Evaluation.geometry``); each
        x/y pair in one call: ``d = p - p_prev - V dt c``, ``e_i = d / |d|``, ``s = v - V c``,
        ``q_i = (s - (s.e_i) e_i) / |d|``."""
        d0 = self._d0
        headings = headings.transpose(2, 0, 1)                       # (N, S, K) against d0 (2, N, S, 1)
        out = np.empty((14,) + headings.shape)
        cs = out[0:2]
        np.cos(headings, out=out[0])
        np.sin(headings, out=out[1])
        d = d0 - self.step_length * cs
        squares = d * d
        ir = out[2]
        np.add(squares[0], squares[1], out=ir)
        np.sqrt(ir, out=ir)
        np.divide(1.0, ir, out=ir)
        sv = out[3:5]
        np.subtract(self._velocity, self.speed * cs, out=sv)
        e = out[6:8]
        np.multiply(d, ir, out=e)
        products = sv * e
        se = out[5]
        np.add(products[0], products[1], out=se)
        np.multiply(sv - se * e, ir, out=out[8:10])
        np.add(self._target, out[6:10], out=out[10:14])        # (g, q) = (e0, q0) + (e_i, q_i)
        return out

    def _uav_terms(self, geometry) -> np.ndarray:
        """Each UAV's terms of B's upper triangle (10, N, S, K): 13 products in one call, then the
        Doppler parts of the three entries with a delay part (00, 01, 11: ``_DELAY``) added."""
        rows = geometry[10:]                                         # g_x, g_y, q_x, q_y: (4, N, S, K)
        products = (self.w_products * rows.take(_XU, axis=0)) * rows.take(_YV, axis=0)   # (13, N, S, K)
        np.add(products[0:2], products[10:12], out=products[0:2])
        np.add(products[4], products[12], out=products[4])
        return products[:10]

    def _information_of(self, geometry) -> np.ndarray:
        """Upper triangle of B (10, S, K) from each UAV's terms, added in UAV order."""
        terms = self._uav_terms(geometry)
        if terms.shape[1] <= 4 or terms[:, 0].size > _ACCUMULATE_MAX:
            # a few UAVs, or many candidates (the global search): N adds in place beat accumulate's strided copy
            total = self._info + terms[:, 0]
            for i in range(1, terms.shape[1]):
                np.add(total, terms[:, i], out=total)
            return total
        # (info + t_0) + t_1 + ...: accumulate adds in index order, one term at a time
        terms[:, 0] += self._info
        return np.add.accumulate(terms, axis=1)[:, -1]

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
        terms = self._uav_terms(self._geometry(previous[:, None, :] + axis_offsets[None, :, None]))   # (10, N, S, g)
        total = self._info.reshape((10, self.count) + (1,) * n)
        for i in range(n):
            shape = [10, self.count] + [1] * n
            shape[2 + i] = m
            total = total + terms[:, i].reshape(shape)
        return total.reshape(10, self.count, -1)

    def grid_best(self, previous, axis_offsets, block: int = 8192) -> np.ndarray:
        """Index (S,) of each problem's best point of its full grid (``grid_information``'s order),
        a few problems at a time (about ``block`` grid points: the arrays stay in cache)."""
        previous = np.asarray(previous, dtype=float).reshape(self.count, self.n)
        size = max(1, block // np.asarray(axis_offsets).size ** self.n)
        return np.concatenate([part._rank_of(part.grid_information(previous[rows], axis_offsets)).argmin(axis=1)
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
        part._use_block(self._block[:, :, rows])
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
        """Z in ``dJ = -tr(Z dB)``, as ``Z[a][b]`` (4, 4, S, K)."""
        raise NotImplementedError

    def _gradient(self, geometry, z) -> np.ndarray:
        """``dJ/dpsi_i = -2 sum_a w_a dh_a^T Z h_a`` (S, K, N), with ``dh`` from
        ``d' = -dp_i/dpsi = V dt (s, -c)``, ``s' = -du_i/dpsi = V (s, -c)``: ``r' = e.d'``,
        ``e' = (d' - e r')/r``, ``q_i' = (s' - (s'.e + s.e') e - (s.e) e')/r - q_i r'/r``
        (each x/y pair in one call)."""
        ir, se = geometry[2], geometry[5]
        sv, e, qi = geometry[3:5], geometry[6:8], geometry[8:10]
        gx, gy, qx, qy = geometry[10:14]
        z = z[:, :, None]                                         # Z[a][b]: (1, S, K) against (N, S, K)
        sc = geometry[1::-1]                                      # (s, c)
        dd = self._step_pair * sc                                 # d' = V dt (s, -c)
        ds = self._speed_pair * sc                                # s' = V (s, -c)
        products = e * dd
        dr = products[0] + products[1]
        de = (dd - e * dr) * ir
        products = ds * e
        more = sv * de
        dse = products[0] + products[1] + more[0] + more[1]
        dq = ((ds - dse * e) - se * de) * ir - qi * (dr * ir)
        # delay row h = (gx, gy, 0, 0), Doppler row h = (qx, qy, gx, gy)
        products = de * (z[0:2, 0] * gx + z[0:2, 1] * gy)
        delay = products[0] + products[1]
        zh = z[:, 0] * qx + z[:, 1] * qy + z[:, 2] * gx + z[:, 3] * gy       # Z h, (4, N, S, K)
        products = dq * zh[0:2]
        more = de * zh[2:4]
        doppler = products[0] + products[1] + more[0] + more[1]
        return (-2.0 * (self._w_delay * delay + self._w_doppler * doppler)).transpose(1, 2, 0)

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
        # sum_e w_e B^-1_e over the entries of non-zero weight, in entry order, + tr Q (the weights in
        # one call, the sum term by term: numpy's accumulate along an outer axis is slow); the
        # gradient's Z comes from the same L^-1 (at the candidate it picks)
        m = _inverse_factor(_cholesky(b))
        terms = _gram(m, self.ata_entries) * self.ata_values.reshape((-1,) + (1,) * (b.ndim - 1))
        total = terms[0] + terms[1] if len(terms) > 1 else terms[0].copy()
        for term in terms[2:]:
            np.add(total, term, out=total)
        return np.add(total, self.q_trace, out=total), m

    def _z(self, extra):
        b_inv = _full(_gram(extra))
        z = b_inv @ self.ata @ b_inv                              # Z = B^-1 A^T A B^-1, (S, K, 4, 4)
        # its upper triangle mirrored below it (a rounded product is not exactly symmetric), as Z[a][b]
        return z.reshape(-1, 16).T[_MIRROR].reshape((4, 4) + z.shape[:-2])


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
        return _inverse(extra)[_ENTRY]                           # B^-1 as Z[a][b]

    def innovation_covariance(self, headings) -> np.ndarray:
        """``S = H P- H^T + R`` for headings (N,) of the one problem (the textbook form, for checks)."""
        self._one()
        pos, vel, _, _ = candidate_receivers(self.prev_positions, np.asarray(headings, dtype=float),
                                             self.speed, self.dt)
        h = bistatic.jacobian(self.state, pos, vel)
        return h @ self.cov @ h.T + np.diag(self.variances)


PROBLEMS = {"osa": OneStepAheadProblem, "mem": EntropyProblem}
