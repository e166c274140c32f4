"""Echo-to-track association of one step, for T predicted tracks and N UAVs' unordered echoes.

Costs (negative log-likelihood ratios against clutter): echo ``z`` of UAV i assigned to track t costs
``c = NIS/2 + log det(2 pi S)/2 - log Pd + log lambda`` with ``S = H_i P- H_i^T + R_i`` (2 x 2) and ``lambda`` the
clutter density; track t missed at UAV i costs ``-log(1 - Pd)``. Only echoes inside the chi-square gate
(``NIS <= gate``, per UAV at the prediction) are candidates.

* ``gnn``: the global nearest neighbour over every UAV's echoes of the step *jointly*. Each UAV's
  cheapest assignment (``linear_sum_assignment`` on the gated costs) is where it starts; when some echo
  could go to two tracks (or a track take two echoes), the combinations of each UAV's three cheapest
  assignments are scored by every track's joint cost (its echoes' stacked innovation against the full
  ``S = H P- H^T + R``, correlated through the prediction), the best kept, and a coordinate descent follows:
  UAV after UAV,
  its assignment is solved again against each track conditioned on the echoes the other UAVs give it
  (the linearised update at the prediction, in information form), until a sweep changes nothing. The joint
  cost of a track's echoes is the sum of these conditional costs (chain rule), so every step lowers it, and
  two UAVs cannot pair the echoes of two close targets crosswise (the ghost at the crossing of their delay
  ellipses is inconsistent with the prediction once conditioned). Tracks are then updated in one batch
  EKF update each, at the prediction, with the echoes assigned to them.
* ``jpda``: joint probabilistic association, UAV after UAV (each UAV's events among the tracks it sees,
  the tracks updated by the PDA mixture before the next UAV is associated).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import bistatic

#: the floor of the clutter density (a scenario without clutter): a gated echo always beats a miss
DENSITY_FLOOR = 1e-30
_MISS_FORBIDDEN = 1e6      # the cost of a miss when Pd = 1: worse than any gated echo
_FORBIDDEN = 1e9           # an echo outside the gate, or the miss column of another track
MAX_SWEEPS = 4
#: JPDA: events enumerated per UAV at most; beyond, each track's association ignores the others'
EVENT_LIMIT = 20000


@dataclass(frozen=True)
class Predicted:
    """Every track's predicted measurement at every UAV: h (T, N, 2), H (T, N, 2, 4), S (T, N, 2, 2)."""

    h: np.ndarray
    jacobian: np.ndarray
    innovation_covariance: np.ndarray


def predict_measurements(states, covariances, rx_pos, rx_vel, variances) -> Predicted:
    """``h_i(x-)``, ``H_i`` and ``S_i = H_i P- H_i^T + R_i`` of T tracks at N receivers; ``variances`` is
    diag(R) ``[tau_1..tau_N, f_1..f_N]``."""
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    count, n = states.shape[0], rx_pos.shape[0]
    h, big_h = bistatic.measure_and_jacobian_many(states, np.broadcast_to(rx_pos, (count, n, 2)),
                                                  np.broadcast_to(rx_vel, (count, n, 2)))
    h = np.stack([h[:, :n], h[:, n:]], axis=-1)                                  # (T, N, 2)
    jac = np.stack([big_h[:, :n], big_h[:, n:]], axis=2)                         # (T, N, 2, 4)
    s = jac @ np.asarray(covariances, dtype=float)[:, None] @ np.swapaxes(jac, -1, -2)
    r = np.stack([variances[:n], variances[n:]], axis=-1)                        # (N, 2)
    s[..., 0, 0] += r[:, 0]
    s[..., 1, 1] += r[:, 1]
    return Predicted(h, jac, 0.5 * (s + np.swapaxes(s, -1, -2)))


def nis_and_logdet(h, s, z) -> tuple[np.ndarray, np.ndarray]:
    """``y^T S^-1 y`` (T, E) of echoes ``z`` (E, 2) against predictions ``h`` (T, 2), ``S`` (T, 2, 2), and
    ``log det(2 pi S)`` (T,), by the closed-form 2 x 2 inverse."""
    y = z[None, :, :] - h[:, None, :]
    s00, s01, s11 = s[:, 0, 0, None], s[:, 0, 1, None], s[:, 1, 1, None]
    det = s00 * s11 - s01 * s01
    with np.errstate(invalid="ignore", divide="ignore"):
        nis = (s11 * y[..., 0] ** 2 - 2.0 * s01 * y[..., 0] * y[..., 1] + s00 * y[..., 1] ** 2) / det
        logdet = np.log((2.0 * math.pi) ** 2 * det[:, 0])
    return nis, logdet


def costs(nis, logdet, gate, log_pd, log_density) -> np.ndarray:
    """Pair costs (T, E), ``inf`` outside the gate."""
    c = 0.5 * nis + 0.5 * logdet[:, None] - log_pd + log_density
    return np.where(np.isfinite(nis) & (nis <= gate), c, np.inf)


def assign(cost: np.ndarray, miss_cost: float) -> np.ndarray:
    """The cheapest assignment of T tracks to E echoes or to their miss: echo index per track, -1 for a miss."""
    count, echoes = cost.shape
    if count == 0:
        return np.zeros(0, dtype=int)
    if echoes == 0 or not np.isfinite(cost).any():
        return np.full(count, -1)
    matrix = np.full((count, echoes + count), _FORBIDDEN)
    matrix[:, :echoes] = np.where(np.isfinite(cost), cost, _FORBIDDEN)
    matrix[np.arange(count), echoes + np.arange(count)] = miss_cost
    rows, cols = linear_sum_assignment(matrix)
    out = np.full(count, -1)
    picked = (cols < echoes) & np.isfinite(cost[rows, np.minimum(cols, echoes - 1)])
    out[rows[picked]] = cols[picked]
    return out


def miss_cost(detection_probability: float) -> float:
    return _MISS_FORBIDDEN if detection_probability >= 1.0 else -math.log1p(-detection_probability)


@dataclass
class Settings:
    """What the association needs of the scenario."""

    gate: float
    detection_probability: float
    clutter_density: float
    variances: np.ndarray      # diag(R), [tau_1..tau_N, f_1..f_N]

    @property
    def log_pd(self) -> float:
        return math.log(self.detection_probability)

    @property
    def log_density(self) -> float:
        return math.log(max(self.clutter_density, DENSITY_FLOOR))


def _ambiguous(gated: list[np.ndarray]) -> bool:
    """True if some UAV has a track with two gated echoes or an echo gated by two tracks."""
    return any(g.size and (g.sum(axis=0).max() > 1 or g.sum(axis=1).max() > 1) for g in gated)


def miss_evidence(detection_probability: float) -> float:
    """The log-likelihood ratio a UAV's missing echo adds to a track, ``log(1 - Pd)``; 0 at ``Pd = 1``, where
    a missing echo is one the gate refused (an outlier), not evidence that the target is not there."""
    return 0.0 if detection_probability >= 1.0 else math.log1p(-detection_probability)


def gnn(states, covariances, echoes: list[np.ndarray], rx_pos, rx_vel, settings: Settings):
    """Joint GNN: per track, the index of the echo of each UAV it is given (T, N), -1 for none; the gate
    table per UAV (T, E_i) (which echoes fell in some track's gate); and each track's log-likelihood ratio
    of the step against clutter (T,): ``sum`` over its echoes of ``log(Pd N(z; h, S) / lambda)`` (the
    negated pair costs at the prediction) and over its missing ones of ``miss_evidence``."""
    count, n = len(states), rx_pos.shape[0]
    assigned = np.full((count, n), -1)
    if count == 0:
        return assigned, [np.zeros((0, len(z)), dtype=bool) for z in echoes], np.zeros(0)
    pred = predict_measurements(states, covariances, rx_pos, rx_vel, settings.variances)
    miss = miss_cost(settings.detection_probability)
    cost, gated = [], []
    for i, z in enumerate(echoes):
        nis, logdet = nis_and_logdet(pred.h[:, i], pred.innovation_covariance[:, i], z)
        c = costs(nis, logdet, settings.gate, settings.log_pd, settings.log_density)
        cost.append(c)
        gated.append(np.isfinite(c))
        assigned[:, i] = assign(c, miss)
    if _ambiguous(gated):
        best = _best_combination(cost, miss, states, covariances, echoes, pred, settings)
        if best is not None:
            assigned[:] = best
        _coordinate_descent(assigned, states, covariances, echoes, pred, gated, settings, miss)
    evidence = np.zeros(count)
    missing = miss_evidence(settings.detection_probability)
    for i, c in enumerate(cost):
        have = assigned[:, i] >= 0
        evidence[have] -= c[have, assigned[have, i]]
        evidence[~have] += missing
    return assigned, gated, evidence


def _options(cost: np.ndarray, miss: float, keep: int) -> list[tuple[float, tuple]]:
    """The ``keep`` cheapest assignments of one UAV's echoes (each track an echo of its gate or a miss,
    each echo to one track at most), as (cost, echo per track); None if there are too many to list."""
    count = cost.shape[0]
    choices = [np.flatnonzero(np.isfinite(cost[t])).tolist() for t in range(count)]
    if math.prod(len(c) + 1 for c in choices) > EVENT_LIMIT:
        return None
    found = []

    def walk(t, used, total, pick):
        if t == count:
            found.append((total, tuple(pick)))
            return
        walk(t + 1, used, total + miss, pick + [-1])
        for j in choices[t]:
            if j not in used:
                walk(t + 1, used | {j}, total + float(cost[t, j]), pick + [j])

    walk(0, frozenset(), 0.0, [])
    return sorted(found)[:keep]


def _track_cost(t: int, picks: tuple, states, covariances, echoes, pred, settings, miss) -> float:
    """A track's joint cost of the echoes ``picks`` (one per UAV, -1 for none): ``NIS/2 + log det(2 pi S)/2``
    of the stacked innovations with the full ``S = H P- H^T + R`` (the UAVs' innovations are correlated
    through the prediction), plus the per-echo ``-log Pd + log lambda`` and the misses."""
    uavs = [i for i, j in enumerate(picks) if j >= 0]
    total = miss * (len(picks) - len(uavs))
    if not uavs:
        return total
    n = len(picks)
    y = np.concatenate([echoes[i][picks[i]] - pred.h[t, i] for i in uavs])
    jac = np.concatenate([pred.jacobian[t, i] for i in uavs])
    r = np.concatenate([[settings.variances[i], settings.variances[n + i]] for i in uavs])
    s = jac @ covariances[t] @ jac.T + np.diag(r)
    sign, logdet = np.linalg.slogdet(2.0 * math.pi * s)
    return total + 0.5 * float(y @ np.linalg.solve(s, y)) + 0.5 * logdet + len(uavs) * (
        settings.log_density - settings.log_pd)


def _best_combination(cost, miss, states, covariances, echoes, pred, settings, keep: int = 3):
    """The cheapest joint hypothesis (T, N) among the combinations of each UAV's ``keep`` cheapest
    assignments, by the tracks' joint costs; None if some UAV has too many assignments to list."""
    options = [_options(c, miss, keep) if c.shape[1] else [(0.0, (-1,) * c.shape[0])] for c in cost]
    if any(o is None for o in options):
        return None
    if math.prod(len(o) for o in options) > EVENT_LIMIT:
        return None
    cache: dict = {}
    best, best_total = None, math.inf
    for combination in itertools.product(*options):
        picks = np.array([pick for _, pick in combination]).T             # (T, N)
        total = 0.0
        for t in range(picks.shape[0]):
            key = (t, tuple(picks[t].tolist()))
            if key not in cache:
                cache[key] = _track_cost(t, key[1], states, covariances, echoes, pred, settings, miss)
            total += cache[key]
        if total < best_total:
            best, best_total = picks, total
    return best


def _coordinate_descent(assigned, states, covariances, echoes, pred, gated, settings, miss) -> None:
    """Re-solve each UAV's assignment against the tracks conditioned on the other UAVs' echoes, in place."""
    n = len(echoes)
    variances = np.stack([settings.variances[:n], settings.variances[n:]], axis=-1)        # (N, 2)
    jac = pred.jacobian                                                                    # (T, N, 2, 4)
    weighted = jac / variances[None, :, :, None]                                           # R^-1 H
    info_terms = np.swapaxes(jac, -1, -2) @ weighted                                       # H^T R^-1 H (T, N, 4, 4)
    prior_info = np.linalg.inv(covariances)
    prior_vec = (prior_info @ states[..., None])[..., 0]
    for _ in range(MAX_SWEEPS):
        changed = False
        for i in range(n):
            if not gated[i].any():
                continue
            y_info, y_vec = prior_info.copy(), prior_vec.copy()
            for k in range(n):
                if k == i:
                    continue
                have = assigned[:, k] >= 0
                if not have.any():
                    continue
                z = echoes[k][assigned[have, k]]                                           # (t, 2)
                pseudo = z - pred.h[have, k] + (jac[have, k] @ states[have][..., None])[..., 0]
                y_info[have] += info_terms[have, k]
                y_vec[have] += (np.swapaxes(weighted[have, k], -1, -2) @ pseudo[..., None])[..., 0]
            cov = np.linalg.inv(y_info)
            mean = (cov @ y_vec[..., None])[..., 0]
            h = pred.h[:, i] + (jac[:, i] @ (mean - states)[..., None])[..., 0]
            s = jac[:, i] @ cov @ np.swapaxes(jac[:, i], -1, -2)
            s[:, 0, 0] += variances[i, 0]
            s[:, 1, 1] += variances[i, 1]
            nis, logdet = nis_and_logdet(h, s, echoes[i])
            c = np.where(gated[i], 0.5 * nis + 0.5 * logdet[:, None] - settings.log_pd + settings.log_density,
                         np.inf)
            again = assign(c, miss)
            if not np.array_equal(again, assigned[:, i]):
                assigned[:, i] = again
                changed = True
        if not changed:
            return


def _clusters(gated: np.ndarray) -> list[np.ndarray]:
    """The tracks (rows of ``gated``, (T, E)) in groups that share no gated echo with another group."""
    count = gated.shape[0]
    parent = list(range(count))

    def root(t):
        while parent[t] != t:
            parent[t] = parent[parent[t]]
            t = parent[t]
        return t
    for j in np.flatnonzero(gated.sum(axis=0) > 1).tolist():
        tracks = np.flatnonzero(gated[:, j]).tolist()
        for t in tracks[1:]:
            parent[root(t)] = root(tracks[0])
    groups: dict = {}
    for t in range(count):
        groups.setdefault(root(t), []).append(t)
    return [np.array(g) for g in groups.values()]


def _events(log_g: np.ndarray, log_miss: float) -> np.ndarray:
    """Marginal association probabilities (T, E+1; column E is the miss) over every feasible joint event
    (each echo to at most one track), from the log-likelihood ratios ``log_g`` (T, E; -inf outside the gate).
    Tracks that share no gated echo are independent: the events are enumerated per cluster; a cluster of
    more than ``EVENT_LIMIT`` events is treated track by track."""
    count, echoes = log_g.shape
    beta = np.zeros((count, echoes + 1))
    gated = np.isfinite(log_g)
    for group in _clusters(gated):
        used = np.flatnonzero(gated[group].any(axis=0))
        sub = log_g[np.ix_(group, used)]
        part = _cluster_events(sub, log_miss)
        beta[np.ix_(group, used)] = part[:, :-1]
        beta[group, echoes] = part[:, -1]
    return beta


def _cluster_events(log_g: np.ndarray, log_miss: float) -> np.ndarray:
    """``_events`` of one cluster (T, E) -> (T, E+1)."""
    count, echoes = log_g.shape
    options = [np.flatnonzero(np.isfinite(log_g[t])) for t in range(count)]
    beta = np.zeros((count, echoes + 1))
    if count == 1 or math.prod(len(o) + 1 for o in options) > EVENT_LIMIT:
        for t in range(count):                      # each track alone (a PDA per track)
            w = np.append(log_g[t], log_miss)
            w = np.exp(w - np.max(w))
            beta[t] = w / w.sum()
        return beta
    weights, picks = [], []

    def walk(t, used, log_w, pick):
        if t == count:
            weights.append(log_w)
            picks.append(tuple(pick))
            return
        walk(t + 1, used, log_w + log_miss, pick + [echoes])
        for j in options[t].tolist():
            if j not in used:
                walk(t + 1, used | {j}, log_w + log_g[t, j], pick + [j])

    walk(0, frozenset(), 0.0, [])
    w = np.exp(np.array(weights) - max(weights))
    w /= w.sum()
    for weight, pick in zip(w.tolist(), picks):
        beta[np.arange(count), list(pick)] += weight
    return beta


def jpda(states, covariances, echoes: list[np.ndarray], rx_pos, rx_vel, settings: Settings):
    """JPDA, UAV after UAV: the updated states (T, 4) and covariances (T, 4, 4), each track's log-likelihood
    ratio of the step against clutter (T,): ``sum`` over the UAVs of ``log((1 - Pd) + sum_j Pd N(z_j) / lambda)``
    (the miss term left out at ``Pd = 1`` unless nothing was gated), and per UAV which echoes fell in some gate."""
    states, covs = np.array(states, dtype=float), np.array(covariances, dtype=float)
    count, n = states.shape[0], rx_pos.shape[0]
    detected = np.zeros(count)
    gated_all = []
    log_miss = math.log(max(1.0 - settings.detection_probability, DENSITY_FLOOR))
    for i, z in enumerate(echoes):
        if count == 0:
            gated_all.append(np.zeros((0, len(z)), dtype=bool))
            continue
        pred = predict_measurements(states, covs, rx_pos[i:i + 1], rx_vel[i:i + 1],
                                    np.array([settings.variances[i], settings.variances[n + i]]))
        h, jac, s = pred.h[:, 0], pred.jacobian[:, 0], pred.innovation_covariance[:, 0]
        nis, logdet = nis_and_logdet(h, s, z)
        c = costs(nis, logdet, settings.gate, settings.log_pd, settings.log_density)
        gated_all.append(np.isfinite(c))
        beta = _events(-c, log_miss)
        with np.errstate(divide="ignore"):
            ratio = np.where(np.isfinite(c), np.exp(-c), 0.0).sum(axis=1)
            missing = 1.0 - settings.detection_probability
            detected += np.where((missing > 0) | (ratio > 0), np.log(missing + ratio), 0.0)
        y = z[None, :, :] - h[:, None, :]                                    # (T, E, 2)
        nu = np.einsum("te,tec->tc", beta[:, :-1], y)
        spread = np.einsum("te,tec,ted->tcd", beta[:, :-1], y, y) - nu[:, :, None] * nu[:, None, :]
        gain = covs @ np.swapaxes(jac, -1, -2) @ np.linalg.inv(s)           # (T, 4, 2)
        states = states + (gain @ nu[..., None])[..., 0]
        b0 = beta[:, -1, None, None]
        kskt = gain @ s @ np.swapaxes(gain, -1, -2)
        covs = covs - (1.0 - b0) * kskt + gain @ spread @ np.swapaxes(gain, -1, -2)
        covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    return states, covs, detected, gated_all
