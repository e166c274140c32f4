"""Tracks born from echoes: two UAVs' echoes fix a target, a third (or more) confirms it.

Delay ellipses of UAVs a and b (transmitter at the origin): ``|p| + |p - p_a| = tau_a``. Squaring
``|p - p_a| = tau_a - r`` with ``r = |p|`` gives ``p.p_a = (|p_a|^2 - tau_a^2)/2 + tau_a r``: with b's, ``p`` is
linear in ``r``, ``p = alpha + beta r``, and ``|p| = r`` is a quadratic in ``r`` (two roots at most, each kept
if ``0 < r <= min(tau_a, tau_b)``). The Dopplers are linear in the velocity: ``g_i . v = f_i + u_i . e_i`` with
``g_i = e0 + e_i``. A candidate faster than ``measurement.max_target_speed`` is dropped. Its covariance is the
linearised ``J^-1 R J^-T`` of the four equations. It is kept if the echoes of at least ``birth_uavs - 2``
other UAVs fall in its chi-square gate; the kept candidates take their echoes greedily, lowest total NIS
first (an echo starts one track at most), and each becomes a tentative track updated with its echoes.
The anchor pair of UAVs changes from step to step (every pair in turn); only the echo pairs whose delays
differ by at most the pair's baseline are solved (the triangle inequality).
"""

from __future__ import annotations

import itertools

import numpy as np

from .. import bistatic, ekf
from .association import predict_measurements

#: tracks born per step at most (the best candidates)
MAX_BIRTHS = 8


def pair_candidates(za: np.ndarray, zb: np.ndarray, pa, pb, ua, ub, max_speed: float):
    """States (C, 4) consistent with every pair of an echo of UAV a (Ea, 2) and one of UAV b (Eb, 2), and
    the pair each came from (C, 2)."""
    pa, pb, ua, ub = (np.asarray(v, dtype=float) for v in (pa, pb, ua, ub))
    g = np.array([pa, pb])
    if abs(np.linalg.det(g)) < 1e-6:
        return np.zeros((0, 4)), np.zeros((0, 2), dtype=int)
    ia, ib = _delay_pairs(za[:, 0], zb[:, 0], float(np.linalg.norm(pa - pb)))
    ta, tb = za[ia, 0], zb[ib, 0]
    inv = np.linalg.inv(g)
    const = np.stack([(pa @ pa - ta * ta) / 2.0, (pb @ pb - tb * tb) / 2.0], axis=-1) @ inv.T     # (P, 2)
    slope = np.stack([ta, tb], axis=-1) @ inv.T
    qa = (slope * slope).sum(-1) - 1.0
    qb = 2.0 * (const * slope).sum(-1)
    qc = (const * const).sum(-1)
    disc = qb * qb - 4.0 * qa * qc
    out, pairs = [], []
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(disc)
        for sign in (-1.0, 1.0):
            r = (-qb + sign * root) / (2.0 * qa)
            ok = np.isfinite(r) & (r > 0.0) & (r <= np.minimum(ta, tb))
            p = const[ok] + slope[ok] * r[ok, None]
            v = _velocities(p, pa, pb, ua, ub, za[ia[ok], 1], zb[ib[ok], 1])
            fast = np.isfinite(v).all(-1) & (np.hypot(v[:, 0], v[:, 1]) <= max_speed)
            out.append(np.hstack([p, v])[fast])
            pairs.append(np.stack([ia[ok], ib[ok]], axis=-1)[fast])
    return np.vstack(out), np.vstack(pairs)


def _delay_pairs(ta: np.ndarray, tb: np.ndarray, baseline: float) -> tuple[np.ndarray, np.ndarray]:
    """The echo pairs whose delays can belong to one target: ``|tau_a - tau_b| = ||p - p_a| - |p - p_b||
    <= |p_a - p_b|`` (the triangle inequality), found by a search in b's sorted delays."""
    order = np.argsort(tb, kind="stable")
    sorted_tb = tb[order]
    lo = np.searchsorted(sorted_tb, ta - baseline, side="left")
    hi = np.searchsorted(sorted_tb, ta + baseline, side="right")
    counts = hi - lo
    ia = np.repeat(np.arange(ta.size), counts)
    starts = np.repeat(lo - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return ia, order[starts + np.arange(ia.size)]


def _velocities(p, pa, pb, ua, ub, fa, fb):
    """``v`` solving ``g_a . v = f_a + u_a . e_a`` and ``g_b . v = f_b + u_b . e_b`` for each position (C, 2)."""
    e0 = p / np.linalg.norm(p, axis=-1, keepdims=True)
    ea = (p - pa) / np.linalg.norm(p - pa, axis=-1, keepdims=True)
    eb = (p - pb) / np.linalg.norm(p - pb, axis=-1, keepdims=True)
    ga, gb = e0 + ea, e0 + eb
    rhs_a, rhs_b = fa + ea @ ua, fb + eb @ ub
    det = ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.stack([(rhs_a * gb[:, 1] - rhs_b * ga[:, 1]) / det, (ga[:, 0] * rhs_b - gb[:, 0] * rhs_a) / det],
                        axis=-1)


def candidate_covariances(states, rx_pos, rx_vel, variances_pair) -> np.ndarray:
    """``J^-1 R J^-T`` (C, 4, 4) with J the Jacobian of ``[tau_a, tau_b, f_a, f_b]`` at each candidate."""
    count = states.shape[0]
    _, big_h = bistatic.measure_and_jacobian_many(states, np.broadcast_to(rx_pos, (count, 2, 2)),
                                                  np.broadcast_to(rx_vel, (count, 2, 2)))
    with np.errstate(all="ignore"):
        inv = np.linalg.pinv(big_h)
    return (inv * variances_pair[None, None, :]) @ np.swapaxes(inv, -1, -2)


def births(echoes: list[np.ndarray], free: list[np.ndarray], rx_pos, rx_vel, variances, settings, step: int):
    """New tracks' states and covariances (B, 4), (B, 4, 4) from the echoes not in any track's gate
    (``free[i]``: boolean mask of UAV i's echoes), and the echoes each used (list of (uav, echo) pairs)."""
    n = rx_pos.shape[0]
    pairs = list(itertools.combinations(range(n), 2))
    a, b = pairs[step % len(pairs)]
    need = min(settings.birth_uavs, n) - 2
    fa, fb = np.flatnonzero(free[a]), np.flatnonzero(free[b])
    if fa.size == 0 or fb.size == 0:
        return [], [], []
    states, pair = pair_candidates(echoes[a][fa], echoes[b][fb], rx_pos[a], rx_pos[b], rx_vel[a], rx_vel[b],
                                   settings.max_speed)
    if states.shape[0] == 0:
        return [], [], []
    pair = np.stack([fa[pair[:, 0]], fb[pair[:, 1]]], axis=-1)
    covs = candidate_covariances(states, rx_pos[[a, b]], rx_vel[[a, b]],
                                 np.array([variances[a], variances[b], variances[n + a], variances[n + b]]))
    good = np.isfinite(covs).all(axis=(1, 2)) & (np.linalg.eigvalsh(np.nan_to_num(covs))[:, 0] > 0.0)
    states, covs, pair = states[good], covs[good], pair[good]
    others = [k for k in range(n) if k not in (a, b)]
    support = np.zeros(states.shape[0], dtype=int)
    score = np.zeros(states.shape[0])
    best = np.full((states.shape[0], n), -1)
    best[:, a], best[:, b] = pair[:, 0], pair[:, 1]
    for k in others:
        fk = np.flatnonzero(free[k])
        if fk.size == 0 or states.shape[0] == 0:
            continue
        value, pick = _nearest_in_gate(states, covs, echoes[k][fk], rx_pos[k], rx_vel[k],
                                       np.array([variances[k], variances[n + k]]), settings.gate)
        inside = value <= settings.gate
        support += inside
        score += np.where(inside, value, 0.0)
        best[inside, k] = fk[pick[inside]]
    return _take(states, covs, best, support >= need, score, echoes, rx_pos, rx_vel, variances)


def _nearest_in_gate(states, covs, z, rx_pos, rx_vel, variances_pair, gate):
    """Per candidate, the smallest NIS of UAV k's echoes ``z`` (E, 2) and which echo: only the echoes whose
    delay lies within the gate's delay half-width ``sqrt(gate S_tau)`` are looked at (``z`` sorted by delay)."""
    pred = predict_measurements(states, covs, rx_pos[None], rx_vel[None], variances_pair)
    h, s = pred.h[:, 0], pred.innovation_covariance[:, 0]
    order = np.argsort(z[:, 0], kind="stable")
    taus = z[order, 0]
    half = np.sqrt(gate * s[:, 0, 0])
    lo = np.searchsorted(taus, h[:, 0] - half, side="left")
    hi = np.searchsorted(taus, h[:, 0] + half, side="right")
    best_value = np.full(states.shape[0], np.inf)
    best_pick = np.zeros(states.shape[0], dtype=int)
    s00, s01, s11 = s[:, 0, 0], s[:, 0, 1], s[:, 1, 1]
    det = s00 * s11 - s01 * s01
    for offset in range(int(np.max(hi - lo, initial=0))):
        at = lo + offset
        ok = at < hi
        j = order[np.minimum(at, len(order) - 1)]
        y0, y1 = z[j, 0] - h[:, 0], z[j, 1] - h[:, 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            nis = (s11 * y0 * y0 - 2.0 * s01 * y0 * y1 + s00 * y1 * y1) / det
        better = ok & np.isfinite(nis) & (nis < best_value)
        best_value[better], best_pick[better] = nis[better], j[better]
    return best_value, best_pick


def _take(states, covs, best, keep, score, echoes, rx_pos, rx_vel, variances):
    """Greedy: candidates by support then score; each echo used once; updated with the echoes they hold."""
    n = rx_pos.shape[0]
    order = [c for c in np.lexsort((score, -(best >= 0).sum(axis=1))).tolist() if keep[c]]
    taken: set = set()
    born_states, born_covs, born_echoes = [], [], []
    for c in order:
        mine = [(i, int(best[c, i])) for i in range(n) if best[c, i] >= 0]
        if any(e in taken for e in mine):
            continue
        taken.update(mine)
        z = np.full(2 * n, np.nan)
        used = np.array([i for i, _ in mine])
        for i, j in mine:
            z[i], z[n + i] = echoes[i][j]
        result = ekf.update(states[c], covs[c] * 4.0, z, rx_pos, rx_vel, variances, used)
        born_states.append(result.state)
        born_covs.append(result.covariance)
        born_echoes.append(mine)
        if len(born_states) >= MAX_BIRTHS:
            break
    return born_states, born_covs, born_echoes
