"""Bistatic delay/Doppler measurement model, its Jacobian and the Jacobian's heading derivative.

Transmitter at the origin, receivers (UAVs) at ``p_i`` with velocity ``u_i``;
target state ``x = [p, v]``. With ``r0 = |p|``, ``d_i = p - p_i``, ``r_i = |d_i|``:

    tau_i = r0 + r_i                                  (bistatic range sum, m)
    f_i   = v.p / r0 + (v - u_i).d_i / r_i            (bistatic range rate, m/s)

Measurement vector order is ``[tau_1..tau_N, f_1..f_N]``. All functions broadcast
over leading dimensions of the receiver arrays (``(..., N, 2)``).
"""

from __future__ import annotations

import numpy as np


def _geometry(state, rx_pos):
    p = state[:2]
    r0 = np.sqrt(p @ p)
    e0 = p / r0
    d = p - rx_pos                                   # (..., N, 2)
    ri = np.sqrt(np.einsum("...j,...j->...", d, d))  # (..., N)
    ei = d / ri[..., None]
    return p, r0, e0, d, ri, ei


def measure(state: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray) -> np.ndarray:
    """h(x) = [tau_1..tau_N, f_1..f_N] for receivers at ``rx_pos`` moving at ``rx_vel``."""
    p, r0, e0, d, ri, ei = _geometry(state, rx_pos)
    v = state[2:4]
    tau = r0 + ri
    f = (v @ p) / r0 + np.einsum("...j,...j->...", v - rx_vel, ei)
    return np.concatenate([tau, f], axis=-1)


def jacobian(state: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray) -> np.ndarray:
    """H = dh/dx, shape (..., 2N, 4).

    Delay rows ``[g_i, 0, 0]`` with ``g_i = e0 + e_i`` (unit vectors to the target
    from base and receiver). Doppler rows ``[q_i, g_i]`` with
    ``q_i = (I - e0 e0^T) v / r0 + (I - e_i e_i^T)(v - u_i) / r_i``.
    """
    p, r0, e0, d, ri, ei = _geometry(state, rx_pos)
    v = state[2:4]
    s = v - rx_vel
    g = e0 + ei
    q0 = (v - (v @ e0) * e0) / r0
    qi = (s - np.einsum("...j,...j->...", s, ei)[..., None] * ei) / ri[..., None]
    q = q0 + qi
    zeros = np.zeros_like(g)
    delay_rows = np.concatenate([g, zeros], axis=-1)
    doppler_rows = np.concatenate([q, g], axis=-1)
    return np.concatenate([delay_rows, doppler_rows], axis=-2)


def jacobian_heading_derivative(state: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray,
                                dpos_dpsi: np.ndarray, dvel_dpsi: np.ndarray):
    """dH/dpsi_i for receiver i whose position and velocity move with its heading psi_i.

    Only rows i (delay) and N+i (Doppler) of H depend on psi_i; this returns those
    two rows' derivatives, each of shape (..., N, 4): ``d[delay row i]/dpsi_i`` and
    ``d[Doppler row i]/dpsi_i``. With ``d' = -dp_i/dpsi``, ``s' = -du_i/dpsi``:
    ``r' = e.d'``, ``e' = (d' - e r')/r``, ``g' = e'`` and
    ``q' = (s' - (s'.e + s.e') e - (s.e) e')/r - q_i r'/r``.
    """
    p, r0, e0, d, ri, ei = _geometry(state, rx_pos)
    v = state[2:4]
    s = v - rx_vel
    dd = -dpos_dpsi
    ds = -dvel_dpsi
    dr = np.einsum("...j,...j->...", ei, dd)
    de = (dd - ei * dr[..., None]) / ri[..., None]
    se = np.einsum("...j,...j->...", s, ei)
    qi = (s - se[..., None] * ei) / ri[..., None]
    dse = np.einsum("...j,...j->...", ds, ei) + np.einsum("...j,...j->...", s, de)
    dq = (ds - dse[..., None] * ei - se[..., None] * de) / ri[..., None] - qi * (dr / ri)[..., None]
    zeros = np.zeros_like(de)
    return np.concatenate([de, zeros], axis=-1), np.concatenate([dq, de], axis=-1)


def measure_and_jacobian(state: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray):
    """``(h(x), H)`` for receivers (N, 2): ``measure_and_jacobian_many`` of one."""
    h, big_h = measure_and_jacobian_many(np.asarray(state, dtype=float)[None], np.asarray(rx_pos, dtype=float)[None],
                                         np.asarray(rx_vel, dtype=float)[None])
    return h[0], big_h[0]


def measure_and_jacobian_many(states: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray):
    """``(h, H)`` of a stack: target states (S, 4), receivers (S, N, 2); shapes (S, 2N), (S, 2N, 4).

    The formulas of ``measure``/``jacobian`` as element-wise arithmetic (no reductions), so each
    filter's numbers do not depend on the stack; the EKF and the NIS gate use this.
    """
    x, y, vx, vy = (states[:, j:j + 1] for j in range(4))          # (S, 1) each
    r0 = np.sqrt(x * x + y * y)
    e0x, e0y = x / r0, y / r0
    ve = vx * e0x + vy * e0y
    q0x, q0y = (vx - ve * e0x) / r0, (vy - ve * e0y) / r0
    dx, dy = x - rx_pos[..., 0], y - rx_pos[..., 1]                 # (S, N)
    ri = np.sqrt(dx * dx + dy * dy)
    ex, ey = dx / ri, dy / ri
    sx, sy = vx - rx_vel[..., 0], vy - rx_vel[..., 1]
    se = sx * ex + sy * ey
    gx, gy = e0x + ex, e0y + ey
    s_count, n = dx.shape
    big_h = np.zeros((s_count, 2 * n, 4))
    big_h[:, :n, 0] = gx
    big_h[:, :n, 1] = gy
    big_h[:, n:, 0] = q0x + (sx - se * ex) / ri
    big_h[:, n:, 1] = q0y + (sy - se * ey) / ri
    big_h[:, n:, 2] = gx
    big_h[:, n:, 3] = gy
    return np.concatenate([r0 + ri, ve + se], axis=1), big_h


def jacobian_batch(states: np.ndarray, rx_pos: np.ndarray, rx_vel: np.ndarray) -> np.ndarray:
    """``jacobian`` for a batch of target states (K, 4) with receivers (K, N, 2) each; shape (K, 2N, 4)."""
    p = states[:, None, :2]                                   # (K, 1, 2)
    v = states[:, None, 2:4]
    r0 = np.sqrt(np.sum(p * p, axis=-1, keepdims=True))      # (K, 1, 1)
    e0 = p / r0
    d = p - rx_pos
    ri = np.sqrt(np.sum(d * d, axis=-1, keepdims=True))      # (K, N, 1)
    ei = d / ri
    s = v - rx_vel
    g = e0 + ei
    q = (v - np.sum(v * e0, axis=-1, keepdims=True) * e0) / r0 + (s - np.sum(s * ei, axis=-1, keepdims=True) * ei) / ri
    k, n = rx_pos.shape[0], rx_pos.shape[1]
    big_h = np.zeros((k, 2 * n, 4))
    big_h[:, :n, :2] = g
    big_h[:, n:, :2] = q
    big_h[:, n:, 2:] = g
    return big_h
