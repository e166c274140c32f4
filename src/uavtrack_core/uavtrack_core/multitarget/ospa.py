"""Multi-target metrics: OSPA, GOSPA and the per-run label metrics (track swaps, tracked fraction, false tracks).

Positions only, 2-D, in metres. ``c`` is the cut-off, ``p >= 1`` the order; ``d(x, y) = ||x - y||``,
``d_c = min(c, d)``.

* OSPA (Schuhmacher, Vo & Vo 2008), truths ``X`` (n), tracks ``Y`` (m), swapped so that ``m <= n``::

      d = ( (1/n) (min_pi sum_{i<=m} d_c(x_pi(i), y_i)^p + c^p (n - m)) )^(1/p)

  0 when both sets are empty, ``c`` when exactly one is. Bounded by ``c``; a metric.
* GOSPA (Rahmathullah, Garcia-Fernandez & Svensson 2017) with ``alpha = 2``::

      d = ( min_assignment sum_{(x, y) assigned} d(x, y)^p + (c^p / 2) (#missed + #false) )^(1/p)

  Only pairs closer than ``c`` are assigned (a pair at ``d >= c`` costs at least as much as leaving both
  unassigned), so the minimum is ``linear_sum_assignment`` on ``d_c^p`` with the pairs at ``d >= c`` counted as
  one missed plus one false. Not normalised: ``d <= c ((n + m) / 2)^(1/p)``; a metric. The two share the
  assignment: with ``N = max(n, m)``, ``GOSPA^p = N OSPA^p - (c^p / 2) |n - m|``.

Label metrics (one run, a list over steps; only confirmed tracks count): each step the truths are matched to the
confirmed tracks by the GOSPA assignment. A target's *evaluated steps* are the steps it is present on after its
first ``burn_in`` of them; its *own track* is the track id matched to it most often on those steps (a tie goes
to the one matched first). ``tracked_fraction`` = evaluated steps matched to the own track / evaluated steps;
``swaps`` = changes of the matched track id between consecutive matched evaluated steps (unmatched steps between
them do not count, so a track lost and reacquired under the same id is no swap; two targets exchanging tracks
is one swap each). A *false track* is a confirmed track id matched to no target on more than half of the steps
on which it is confirmed (all steps, no burn-in). Time averages of the series are the caller's ``np.mean``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class GospaParts:
    """GOSPA and its decomposition: ``distance^p = localisation + (c^p / 2) (missed + false)``.

    ``assignment``: int array (k, 2) of (truth index, track index) pairs closer than ``c``.
    """

    distance: float
    localisation: float
    missed: int
    false: int
    assignment: np.ndarray


@dataclass(frozen=True)
class LabelMetrics:
    """Per-run label metrics keyed by target id (targets with at least one evaluated step)."""

    tracked_fraction: dict
    worst_tracked_fraction: float
    swaps: dict
    track_swaps: int
    false_tracks: int


def _points(xy, name: str) -> np.ndarray:
    """``xy`` as a float (k, 2) array; an empty input is (0, 2)."""
    points = np.asarray(xy, dtype=float)
    if points.size == 0:
        return points.reshape(0, 2)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"{name} must be an (k, 2) array of positions, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} holds a non-finite position")
    return points


def _check_parameters(cutoff: float, order: float) -> None:
    if not (np.isfinite(cutoff) and cutoff > 0.0):
        raise ValueError(f"cutoff must be a positive finite distance, got {cutoff}")
    if not (np.isfinite(order) and order >= 1.0):
        raise ValueError(f"order must be a finite number >= 1, got {order}")


def _assign(truth: np.ndarray, track: np.ndarray, cutoff: float, order: float):
    """The assignment minimising ``sum d_c^p``: (rows, cols, distances of those pairs)."""
    if len(truth) == 0 or len(track) == 0:
        empty = np.zeros(0, dtype=int)
        return empty, empty, np.zeros(0)
    distances = np.linalg.norm(truth[:, None, :] - track[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(np.minimum(distances, cutoff) ** order)
    return rows, cols, distances[rows, cols]


def ospa(truth_xy, track_xy, cutoff: float, order: float) -> float:
    """OSPA distance of order ``order`` and cut-off ``cutoff`` between two sets of 2-D positions (m)."""
    _check_parameters(cutoff, order)
    truth, track = _points(truth_xy, "truth_xy"), _points(track_xy, "track_xy")
    n, m = max(len(truth), len(track)), min(len(truth), len(track))
    if n == 0:
        return 0.0
    _, _, distances = _assign(truth, track, cutoff, order)
    total = np.sum(np.minimum(distances, cutoff) ** order) + cutoff**order * (n - m)
    return float(min((total / n) ** (1.0 / order), cutoff))


def gospa(truth_xy, track_xy, cutoff: float, order: float) -> GospaParts:
    """GOSPA (alpha = 2) of order ``order`` and cut-off ``cutoff``, with its localisation/missed/false parts."""
    _check_parameters(cutoff, order)
    truth, track = _points(truth_xy, "truth_xy"), _points(track_xy, "track_xy")
    rows, cols, distances = _assign(truth, track, cutoff, order)
    kept = distances < cutoff
    localisation = float(np.sum(distances[kept] ** order))
    assigned = int(np.count_nonzero(kept))
    missed, false = len(truth) - assigned, len(track) - assigned
    distance = (localisation + cutoff**order / 2.0 * (missed + false)) ** (1.0 / order)
    assignment = np.column_stack([rows[kept], cols[kept]]).astype(int).reshape(-1, 2)
    return GospaParts(float(distance), localisation, missed, false, assignment)


def _series(metric, truth_xy_list, track_xy_list, cutoff, order) -> np.ndarray:
    if len(truth_xy_list) != len(track_xy_list):
        raise ValueError(f"truth_xy_list has {len(truth_xy_list)} steps but track_xy_list {len(track_xy_list)}")
    return np.array([metric(x, y, cutoff, order) for x, y in zip(truth_xy_list, track_xy_list)], dtype=float)


def gospa_series(truth_xy_list, track_xy_list, cutoff: float, order: float) -> np.ndarray:
    """GOSPA distance per step (float array, one entry per step of the lists)."""
    return _series(lambda x, y, c, p: gospa(x, y, c, p).distance, truth_xy_list, track_xy_list, cutoff, order)


def ospa_series(truth_xy_list, track_xy_list, cutoff: float, order: float) -> np.ndarray:
    """OSPA distance per step (float array, one entry per step of the lists)."""
    return _series(ospa, truth_xy_list, track_xy_list, cutoff, order)


def _ids(ids, count: int, name: str, step: int) -> np.ndarray:
    """Step ``step``'s ids as a 1-D array of ``count`` distinct values."""
    ids = np.asarray(ids).reshape(-1)
    if len(ids) != count:
        raise ValueError(f"{name}[{step}] has {len(ids)} ids for {count} positions")
    if len(np.unique(ids)) != len(ids):
        raise ValueError(f"{name}[{step}] repeats an id: {ids.tolist()}")
    return ids


def _step_matches(truth_ids, truth_xy, track_ids, track_xy, track_confirmed, cutoff, order):
    """Per step: ({truth id: matched confirmed track id}, [confirmed track ids], [truth ids present])."""
    lengths = {len(truth_ids), len(truth_xy), len(track_ids), len(track_xy), len(track_confirmed)}
    if len(lengths) != 1:
        raise ValueError("truth_ids, truth_xy, track_ids, track_xy and track_confirmed must have one entry per step")
    steps = []
    for k in range(len(truth_ids)):
        truth = _points(truth_xy[k], f"truth_xy[{k}]")
        track = _points(track_xy[k], f"track_xy[{k}]")
        t_ids = _ids(truth_ids[k], len(truth), "truth_ids", k)
        r_ids = _ids(track_ids[k], len(track), "track_ids", k)
        confirmed = np.asarray(track_confirmed[k], dtype=bool).reshape(-1)
        if len(confirmed) != len(track):
            raise ValueError(f"track_confirmed[{k}] has {len(confirmed)} flags for {len(track)} tracks")
        parts = gospa(truth, track[confirmed], cutoff, order)
        confirmed_ids = r_ids[confirmed]
        matches = {t_ids[i].item(): confirmed_ids[j].item() for i, j in parts.assignment}
        steps.append((matches, [i.item() for i in confirmed_ids], [i.item() for i in t_ids]))
    return steps


def _target_scores(matched: list) -> tuple[float, int]:
    """(tracked fraction, swaps) of one target from its evaluated steps' matched track ids (None: unmatched)."""
    counts = Counter(track for track in matched if track is not None)
    if not counts:
        return 0.0, 0
    best = max(counts.values())
    own = next(track for track in matched if counts.get(track) == best)
    fraction = sum(track == own for track in matched) / len(matched)
    hits = [track for track in matched if track is not None]
    swaps = sum(a != b for a, b in zip(hits, hits[1:]))
    return fraction, swaps


def label_metrics(truth_ids, truth_xy, track_ids, track_xy, track_confirmed, cutoff: float,
                  burn_in: int = 20, order: float = 2.0) -> LabelMetrics:
    """Tracked fraction, swaps and false tracks of one run (lists over steps; see the module docstring).

    ``order`` is the GOSPA order of the per-step matching (it decides between near-equal assignments).
    """
    _check_parameters(cutoff, order)
    if burn_in < 0:
        raise ValueError(f"burn_in must be >= 0, got {burn_in}")
    steps = _step_matches(truth_ids, truth_xy, track_ids, track_xy, track_confirmed, cutoff, order)
    life, histories = Counter(), {}
    confirmed_steps, unmatched_steps = Counter(), Counter()
    for matches, confirmed, present in steps:
        for target in present:
            life[target] += 1
            if life[target] > burn_in:
                histories.setdefault(target, []).append(matches.get(target))
        matched_tracks = set(matches.values())
        for track in confirmed:
            confirmed_steps[track] += 1
            unmatched_steps[track] += track not in matched_tracks
    scores = {target: _target_scores(matched) for target, matched in histories.items()}
    fractions = {target: score[0] for target, score in scores.items()}
    swaps = {target: score[1] for target, score in scores.items()}
    false_tracks = sum(2 * unmatched_steps[track] > confirmed_steps[track] for track in confirmed_steps)
    return LabelMetrics(tracked_fraction=fractions, worst_tracked_fraction=min(fractions.values(), default=1.0),
                        swaps=swaps, track_swaps=sum(swaps.values()), false_tracks=int(false_tracks))
