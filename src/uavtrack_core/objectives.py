"""Heading objectives of one control step and their analytic gradients.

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

Both objectives are evaluated from the Cholesky factor ``B = L L^T`` (``B^-1 = L^-T L^-1``,
``log det B = 2 sum log L_jj``), written out by hand in two kernels that agree to rounding
with each other and with the textbook forms (tests/core/test_derivatives.py):

* scalar (``cost_one``, ``cost_and_gradient``): plain Python floats for one heading set,
  used by the gradient search (a few microseconds; numpy costs ~1 us per call on 4 x 4s);
* batched (``cost``, ``evaluate``, ``grid_costs``): element-wise numpy over K candidates
  (``np.linalg`` would cost ~0.5 us per 4 x 4 matrix), used by the global grid, where
  ``grid_costs`` sums per-UAV terms of B computed once per grid value.
"""

from __future__ import annotations

import math

import numpy as np


_UPPER = ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3))


def _inverse_scalar(b, sqrt=math.sqrt):
    """Upper triangle of ``B^-1`` and ``log det B`` for one SPD 4 x 4 given as its upper triangle
    (``_UPPER`` order), by ``B = L L^T``, ``B^-1 = L^-T L^-1``. Floats, or with
    ``sqrt=np.sqrt`` arrays of a batch (then the log-determinant is left as NaN)."""
    b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = b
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
    inv = (m00 * m00 + m10 * m10 + m20 * m20 + m30 * m30,
           m11 * m10 + m21 * m20 + m31 * m30,
           m22 * m20 + m32 * m30,
           m33 * m30,
           m11 * m11 + m21 * m21 + m31 * m31,
           m22 * m21 + m32 * m31,
           m33 * m31,
           m22 * m22 + m32 * m32,
           m33 * m32,
           m33 * m33)
    if sqrt is not math.sqrt:
        return inv, math.nan
    return inv, 2.0 * math.log(l00 * l11 * l22 * l33)


def _symmetric(upper) -> np.ndarray:
    """4 x 4 array from its upper triangle in ``_UPPER`` order."""
    a = np.empty((4, 4))
    for (i, j), value in zip(_UPPER, upper):
        a[i, j] = a[j, i] = value
    return a


def _upper(a) -> tuple:
    return tuple(float(a[i, j]) for i, j in _UPPER)


def _cholesky4(b):
    """Lower Cholesky factor of a batch of SPD 4 x 4 matrices, element-wise.

    ``b[i][j]`` is entry (i, j) over the batch, shape (K,) (``b`` laid out (4, 4, K)).
    Returns ``(diag, low)``: the four diagonal entries and ``(l10, l20, l30, l21, l31, l32)``.
    """
    l00 = np.sqrt(b[0, 0])
    i00 = 1.0 / l00
    l10, l20, l30 = b[1, 0] * i00, b[2, 0] * i00, b[3, 0] * i00
    l11 = np.sqrt(b[1, 1] - l10 * l10)
    i11 = 1.0 / l11
    l21 = (b[2, 1] - l20 * l10) * i11
    l31 = (b[3, 1] - l30 * l10) * i11
    l22 = np.sqrt(b[2, 2] - l20 * l20 - l21 * l21)
    l32 = (b[3, 2] - l30 * l20 - l31 * l21) / l22
    l33 = np.sqrt(b[3, 3] - l30 * l30 - l31 * l31 - l32 * l32)
    return (l00, l11, l22, l33), (l10, l20, l30, l21, l31, l32)


def _forward(diag, low, rhs):
    """Rows of ``Y = L^-1 R`` for a constant 4 x m ``rhs``; each row (m, K)."""
    l00, l11, l22, l33 = diag
    l10, l20, l30, l21, l31, l32 = low
    y0 = rhs[0][:, None] / l00
    y1 = (rhs[1][:, None] - l10 * y0) / l11
    y2 = (rhs[2][:, None] - l20 * y0 - l21 * y1) / l22
    y3 = (rhs[3][:, None] - l30 * y0 - l31 * y1 - l32 * y2) / l33
    return y0, y1, y2, y3


def _backward(diag, low, y):
    """``X = L^-T Y`` from the rows of Y; returns X laid out (K, 4, m)."""
    l00, l11, l22, l33 = diag
    l10, l20, l30, l21, l31, l32 = low
    y0, y1, y2, y3 = y
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00
    return np.stack([x0, x1, x2, x3]).transpose(2, 0, 1)


_MODEL_CACHE: dict = {}
_EYE4 = np.eye(4)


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
    w = weights.tolist()
    ata = transition.T @ transition
    model = {
        "variances": variances, "weights": weights, "q_trace": float(np.trace(process_noise)),
        "step_length": speed * dt, "sqrt_w_delay": np.sqrt(weights[:n]), "sqrt_w_doppler": np.sqrt(weights[n:]),
        "_s_w": [(w[i], w[n + i]) for i in range(n)],
        "a_t": np.ascontiguousarray(transition.T), "ata": ata,
        # tr(B^-1 A^T A) over the upper triangle: off-diagonal entries count twice
        "_s_ata": tuple(float(ata[i, j]) * (1.0 if i == j else 2.0) for i, j in _UPPER),
        "log_det_r": float(np.sum(np.log(variances))),
    }
    if len(_MODEL_CACHE) > 64:
        _MODEL_CACHE.clear()
    _MODEL_CACHE[key] = model
    return model


class StepProblem:
    """The objective of one step as a function of the N headings (batched over leading axes)."""

    kind = ""

    def __init__(self, state_pred, cov_pred, prev_positions, speed, dt, measurement_variances,
                 transition, process_noise):
        self.state = np.asarray(state_pred, dtype=float)
        self.cov = np.asarray(cov_pred, dtype=float)
        self.prev_positions = np.asarray(prev_positions, dtype=float)
        self.n = self.prev_positions.shape[0]
        self.speed = float(speed)
        self.dt = float(dt)
        self.transition = transition
        # constants of the model (same every step): computed once per distinct model
        model = _model_constants(self.kind, self.speed, self.dt, measurement_variances, transition, process_noise)
        self.__dict__.update(model)
        # target-only geometry, fixed for the step
        x, y, vx, vy = self.state.tolist()
        r0 = math.hypot(x, y)
        e0x, e0y = x / r0, y / r0
        ve = vx * e0x + vy * e0y
        q0x, q0y = (vx - ve * e0x) / r0, (vy - ve * e0y) / r0
        self.e0 = np.array([e0x, e0y])
        self.q0 = np.array([q0x, q0y])
        self.v = np.array([vx, vy])
        self.d0 = self.state[:2] - self.prev_positions          # p - p_prev, (N, 2)
        info = np.linalg.inv(self.cov)
        self.info_pred = 0.5 * (info + info.T)
        # Python floats for the scalar kernel (numpy calls cost ~1 us each)
        i0 = self.info_pred.tolist()
        self._s_info = (i0[0][0], i0[0][1], i0[0][2], i0[0][3], i0[1][1], i0[1][2], i0[1][3],
                        i0[2][2], i0[2][3], i0[3][3])
        self._s_const = (e0x, e0y, q0x, q0y, vx, vy, self.step_length, self.speed)
        self._s_d0 = [tuple(row) for row in self.d0.tolist()]

    # --- geometry -------------------------------------------------------------------------
    def _rows(self, headings):
        """Receiver-dependent parts of H for headings (K, N): ``g = e0 + e_i`` and ``q = q0 + q_i``, plus intermediates."""
        c = np.cos(headings)
        s = np.sin(headings)
        dx = self.d0[:, 0] - self.step_length * c
        dy = self.d0[:, 1] - self.step_length * s
        inv_r = 1.0 / np.sqrt(dx * dx + dy * dy)
        ex = dx * inv_r
        ey = dy * inv_r
        sx = self.v[0] - self.speed * c
        sy = self.v[1] - self.speed * s
        se = sx * ex + sy * ey
        qix = (sx - se * ex) * inv_r
        qiy = (sy - se * ey) * inv_r
        return dict(c=c, s=s, inv_r=inv_r, ex=ex, ey=ey, sx=sx, sy=sy, se=se, qix=qix, qiy=qiy,
                    gx=self.e0[0] + ex, gy=self.e0[1] + ey, qx=self.q0[0] + qix, qy=self.q0[1] + qiy)

    def _weighted_h(self, g):
        """``W^(1/2) H``, shape (K, 2N, 4): delay rows ``[g, 0, 0]``, Doppler rows ``[q, g]``."""
        k, n = g["gx"].shape
        h = np.zeros((k, 2 * n, 4))
        wd, wf = self.sqrt_w_delay, self.sqrt_w_doppler
        h[:, :n, 0] = g["gx"] * wd
        h[:, :n, 1] = g["gy"] * wd
        h[:, n:, 0] = g["qx"] * wf
        h[:, n:, 1] = g["qy"] * wf
        h[:, n:, 2] = g["gx"] * wf
        h[:, n:, 3] = g["gy"] * wf
        return h

    def _weighted_dh(self, g):
        """``W^(1/2) dH/dpsi_i`` rows of each UAV i, shape (K, 2N, 4) (row i delay, N+i Doppler).

        With ``d' = -dp_i/dpsi = V dt (s, -c)``, ``s' = -du_i/dpsi = V (s, -c)``:
        ``r' = e.d'``, ``e' = (d' - e r')/r``, ``q_i' = (s' - (s'.e + s.e') e - (s.e) e')/r - q_i r'/r``.
        """
        c, s, inv_r = g["c"], g["s"], g["inv_r"]
        ex, ey, sx, sy, se = g["ex"], g["ey"], g["sx"], g["sy"], g["se"]
        ddx = self.step_length * s
        ddy = -self.step_length * c
        dsx = self.speed * s
        dsy = -self.speed * c
        dr = ex * ddx + ey * ddy
        dex = (ddx - ex * dr) * inv_r
        dey = (ddy - ey * dr) * inv_r
        dse = dsx * ex + dsy * ey + sx * dex + sy * dey
        dr_r = dr * inv_r
        dqx = (dsx - dse * ex - se * dex) * inv_r - g["qix"] * dr_r
        dqy = (dsy - dse * ey - se * dey) * inv_r - g["qiy"] * dr_r
        return self._weighted_h(dict(gx=dex, gy=dey, qx=dqx, qy=dqy))

    def information(self, headings) -> np.ndarray:
        """``B = P-^-1 + H^T W H`` for headings (..., N); shape (..., 4, 4)."""
        headings = np.asarray(headings, dtype=float)
        flat = headings.reshape(-1, self.n)
        wh = self._weighted_h(self._rows(flat))
        b = self.info_pred + np.swapaxes(wh, 1, 2) @ wh
        return b.reshape(headings.shape[:-1] + (4, 4))

    def grid_information(self, previous, axis_offsets) -> np.ndarray:
        """B on the full product grid ``previous + (a_0, .., a_{N-1})``, each ``a_i`` from ``axis_offsets``.

        Each UAV's term ``H_i^T W_i H_i`` depends on its own heading only, so it is
        computed once per axis value and the grid is their broadcast sum; the flat
        order matches ``meshgrid(..., indexing="ij")`` (UAV 0 slowest). Shape (g^N, 4, 4).
        """
        axis_offsets = np.asarray(axis_offsets, dtype=float)
        n, m = self.n, axis_offsets.size
        headings = np.asarray(previous, dtype=float)[None, :] + axis_offsets[:, None]   # (m, N)
        wh = self._weighted_h(self._rows(headings))                                     # (m, 2N, 4)
        total = self.info_pred
        for i in range(n):
            rows = wh[:, [i, n + i], :]
            term = np.swapaxes(rows, 1, 2) @ rows                                       # (m, 4, 4)
            shape = [1] * n + [4, 4]
            shape[i] = m
            total = total + term.reshape(shape)
        return total.reshape(-1, 4, 4)

    # --- objective --------------------------------------------------------------------------
    def _cost_from_information(self, b, want_z: bool):
        """Costs (K,) from B laid out (4, 4, K); with ``want_z`` also Z (K, 4, 4) of ``dJ = -tr(Z dB)``."""
        raise NotImplementedError

    def evaluate(self, headings, gradient: bool = True):
        """Costs (K,) and, if ``gradient``, gradients (K, N) for headings (K, N)."""
        headings = np.asarray(headings, dtype=float)
        g = self._rows(headings)
        wh = self._weighted_h(g)
        b = self.info_pred + np.swapaxes(wh, 1, 2) @ wh
        cost, z = self._cost_from_information(b.transpose(1, 2, 0), gradient)
        if not gradient:
            return cost, None
        wdh = self._weighted_dh(g)
        t = np.einsum("kai,kai->ka", wdh, wh @ z)       # w_a dh_a^T Z h_a  (Z symmetric)
        n = self.n
        return cost, -2.0 * (t[:, :n] + t[:, n:])

    def cost(self, headings) -> np.ndarray:
        """Costs of candidate heading sets ``headings`` (..., N)."""
        headings = np.asarray(headings, dtype=float)
        cost, _ = self.evaluate(headings.reshape(-1, self.n), gradient=False)
        return cost.reshape(headings.shape[:-1])

    def cost_of_information(self, b) -> np.ndarray:
        """The objective as a function of B (K, 4, 4)."""
        return self._cost_from_information(np.asarray(b, dtype=float).reshape(-1, 4, 4).transpose(1, 2, 0), False)[0]

    def grid_costs(self, previous, axis_offsets) -> np.ndarray:
        """Costs on the full product grid of ``grid_information`` (flat, UAV 0 slowest), shape (g^N,)."""
        axis_offsets = np.asarray(axis_offsets, dtype=float)
        n, m = self.n, axis_offsets.size
        headings = np.asarray(previous, dtype=float)[None, :] + axis_offsets[:, None]
        wh = self._weighted_h(self._rows(headings))                                     # (m, 2N, 4)
        total = self.info_pred.reshape((4, 4) + (1,) * n)
        for i in range(n):
            rows = wh[:, [i, n + i], :]
            term = np.einsum("mai,maj->ijm", rows, rows)                                # (4, 4, m)
            shape = [4, 4] + [1] * n
            shape[2 + i] = m
            total = total + term.reshape(shape)
        return self._cost_from_information(total.reshape(4, 4, -1), False)[0]

    # --- one candidate, scalar arithmetic -----------------------------------------------------
    def _scalar_information(self, headings, keep_rows=True):
        """B's upper triangle (10 floats) and each UAV's rows, for one heading set, in plain floats."""
        e0x, e0y, q0x, q0y, vx, vy, step, speed = self._s_const
        b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = self._s_info
        rows = []
        for (d0x, d0y), (wt, wf), psi in zip(self._s_d0, self._s_w, headings):
            c = math.cos(psi)
            s = math.sin(psi)
            dx = d0x - step * c
            dy = d0y - step * s
            ir = 1.0 / math.sqrt(dx * dx + dy * dy)
            ex = dx * ir
            ey = dy * ir
            sx = vx - speed * c
            sy = vy - speed * s
            se = sx * ex + sy * ey
            qix = (sx - se * ex) * ir
            qiy = (sy - se * ey) * ir
            gx = e0x + ex
            gy = e0y + ey
            qx = q0x + qix
            qy = q0y + qiy
            b00 += wt * gx * gx + wf * qx * qx
            b01 += wt * gx * gy + wf * qx * qy
            b02 += wf * qx * gx
            b03 += wf * qx * gy
            b11 += wt * gy * gy + wf * qy * qy
            b12 += wf * qy * gx
            b13 += wf * qy * gy
            b22 += wf * gx * gx
            b23 += wf * gx * gy
            b33 += wf * gy * gy
            if keep_rows:
                rows.append((c, s, ir, ex, ey, sx, sy, se, qix, qiy, gx, gy, qx, qy, wt, wf))
        return (b00, b01, b02, b03, b11, b12, b13, b22, b23, b33), rows

    def _scalar_gradient(self, z, rows):
        """``dJ/dpsi_i = -2 sum_a w_a dh_a^T Z h_a`` for symmetric Z given as its upper triangle."""
        z00, z01, z02, z03, z11, z12, z13, z22, z23, z33 = z
        _, _, _, _, _, _, step, speed = self._s_const
        grad = []
        for c, s, ir, ex, ey, sx, sy, se, qix, qiy, gx, gy, qx, qy, wt, wf in rows:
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
            delay = dex * (z00 * gx + z01 * gy) + dey * (z01 * gx + z11 * gy)
            zh0 = z00 * qx + z01 * qy + z02 * gx + z03 * gy
            zh1 = z01 * qx + z11 * qy + z12 * gx + z13 * gy
            zh2 = z02 * qx + z12 * qy + z22 * gx + z23 * gy
            zh3 = z03 * qx + z13 * qy + z23 * gx + z33 * gy
            doppler = dqx * zh0 + dqy * zh1 + dex * zh2 + dey * zh3
            grad.append(-2.0 * (wt * delay + wf * doppler))
        return grad

    def _scalar_cost(self, b, want_z):
        raise NotImplementedError

    def _scalar_b(self, headings):
        """B's upper triangle for one heading set: ``_scalar_information`` without the rows (the hot path)."""
        e0x, e0y, q0x, q0y, vx, vy, step, speed = self._s_const
        b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = self._s_info
        cos, sin, sqrt = math.cos, math.sin, math.sqrt
        for (d0x, d0y), (wt, wf), psi in zip(self._s_d0, self._s_w, headings):
            c = cos(psi)
            s = sin(psi)
            dx = d0x - step * c
            dy = d0y - step * s
            ir = 1.0 / sqrt(dx * dx + dy * dy)
            ex = dx * ir
            ey = dy * ir
            sx = vx - speed * c
            sy = vy - speed * s
            se = sx * ex + sy * ey
            gx = e0x + ex
            gy = e0y + ey
            qx = q0x + (sx - se * ex) * ir
            qy = q0y + (sy - se * ey) * ir
            wqx = wf * qx
            wqy = wf * qy
            wgx = wf * gx
            b00 += wt * gx * gx + wqx * qx
            b01 += wt * gx * gy + wqx * qy
            b02 += wqx * gx
            b03 += wqx * gy
            b11 += wt * gy * gy + wqy * qy
            b12 += wqy * gx
            b13 += wqy * gy
            b22 += wgx * gx
            b23 += wgx * gy
            b33 += wf * gy * gy
        return b00, b01, b02, b03, b11, b12, b13, b22, b23, b33

    def cost_one(self, headings) -> float:
        """Cost of one heading set (N,) by the scalar kernel."""
        return self._scalar_cost(self._scalar_b(headings), False)[0]

    def cost_and_gradient(self, headings) -> tuple[float, np.ndarray]:
        """Cost and gradient (N,) at one heading set (N,), by the scalar kernel."""
        b, rows = self._scalar_information(headings)
        cost, z = self._scalar_cost(b, True)
        return cost, np.array(self._scalar_gradient(z, rows))


class OneStepAheadProblem(StepProblem):
    """OSA: minimise tr(P-_{k+1}) = tr(A B^-1 A^T) + tr Q."""

    kind = "osa"

    def _scalar_cost(self, b, want_z):
        inv, _ = _inverse_scalar(b)
        w = self._s_ata
        cost = (w[0] * inv[0] + w[1] * inv[1] + w[2] * inv[2] + w[3] * inv[3] + w[4] * inv[4]
                + w[5] * inv[5] + w[6] * inv[6] + w[7] * inv[7] + w[8] * inv[8] + w[9] * inv[9]) + self.q_trace
        if not want_z:
            return cost, None
        b_inv = _symmetric(inv)
        return cost, _upper(b_inv @ self.ata @ b_inv)

    def _cost_from_information(self, b, want_z):
        if not want_z:
            # tr(B^-1 A^T A) from B^-1's upper triangle (only entries with non-zero weight)
            inv, _ = _inverse_scalar([b[i, j] for i, j in _UPPER], sqrt=np.sqrt)
            cost = self.q_trace
            for w, x in zip(self._s_ata, inv):
                if w != 0.0:
                    cost = cost + w * x
            return cost, None
        diag, low = _cholesky4(b)
        y = _forward(diag, low, self.a_t)                       # rows of L^-1 A^T
        cost = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3]).sum(axis=0) + self.q_trace
        x = _backward(diag, low, y)                             # B^-1 A^T
        return cost, x @ np.swapaxes(x, 1, 2)                   # Z = B^-1 A^T A B^-1


class EntropyProblem(StepProblem):
    """MEM: maximise log det(H P- H^T + R) = log det B + log det P- + log det R."""

    kind = "mem"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # log det P- = -log det P-^-1, from the scalar Cholesky of the information
        _, logdet_info = _inverse_scalar(self._s_info)
        self.log_offset = -logdet_info + self.log_det_r
        self.eye = _EYE4

    def _scalar_cost(self, b, want_z):
        inv, logdet = _inverse_scalar(b)
        return -logdet - self.log_offset, (inv if want_z else None)

    def cost_one(self, headings) -> float:
        """``-log det S`` of one heading set from the Cholesky diagonal of B only."""
        b00, b01, b02, b03, b11, b12, b13, b22, b23, b33 = self._scalar_b(headings)
        sqrt = math.sqrt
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
        return -2.0 * math.log(l00 * l11 * l22 * l33) - self.log_offset

    def _cost_from_information(self, b, want_z):
        diag, low = _cholesky4(b)
        cost = -2.0 * np.log(diag[0] * diag[1] * diag[2] * diag[3]) - self.log_offset
        if not want_z:
            return cost, None
        x = _backward(diag, low, _forward(diag, low, self.eye))  # B^-1
        return cost, x

    def innovation_covariance(self, headings) -> np.ndarray:
        """``S = H P- H^T + R`` for headings (N,) (the textbook form, for checks)."""
        from . import bistatic
        from .uav import candidate_receivers

        pos, vel, _, _ = candidate_receivers(self.prev_positions, np.asarray(headings, dtype=float),
                                             self.speed, self.dt)
        h = bistatic.jacobian(self.state, pos, vel)
        return h @ self.cov @ h.T + np.diag(self.variances)


PROBLEMS = {"osa": OneStepAheadProblem, "mem": EntropyProblem}
