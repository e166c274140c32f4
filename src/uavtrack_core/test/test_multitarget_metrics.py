"""OSPA, GOSPA and the label metrics: hand-computed cases, brute force, the metric axioms, constructed histories."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from uavtrack_core.multitarget.ospa import gospa, gospa_series, label_metrics, ospa, ospa_series

# small sets on a half-metre grid: ties, duplicates and pairs exactly at the cut-off all occur
point_sets = st.lists(st.tuples(st.integers(-12, 12), st.integers(-12, 12)), max_size=4).map(
    lambda points: np.array(points, dtype=float).reshape(-1, 2) / 2.0)
cutoffs = st.sampled_from([0.5, 1.0, 2.5, 4.0, 10.0])
orders = st.sampled_from([1.0, 2.0, 3.0])


def _brute_gospa(x, y, c, p):
    """min over partial injective assignments of sum d^p + c^p / 2 (unassigned), by enumeration."""
    best = math.inf
    for choice in itertools.product(range(-1, len(y)), repeat=len(x)):
        used = [j for j in choice if j >= 0]
        if len(used) != len(set(used)):
            continue
        cost = sum(np.linalg.norm(x[i] - y[j]) ** p for i, j in enumerate(choice) if j >= 0)
        best = min(best, cost + c**p / 2 * (len(x) + len(y) - 2 * len(used)))
    return best ** (1 / p)


def _brute_ospa(x, y, c, p):
    if len(x) < len(y):
        x, y = y, x
    if len(x) == 0:
        return 0.0
    best = min(sum(min(c, np.linalg.norm(x[i] - y[j])) ** p for i, j in zip(perm, range(len(y))))
               for perm in itertools.permutations(range(len(x)), len(y)))
    return ((best + c**p * (len(x) - len(y))) / len(x)) ** (1 / p)


def test_ospa_hand_computed():
    assert ospa([[0, 0]], [[3, 4]], 10.0, 1.0) == pytest.approx(5.0)
    assert ospa([[0, 0]], [[3, 4]], 10.0, 2.0) == pytest.approx(5.0)
    assert ospa([[0, 0]], [[3, 4]], 4.0, 2.0) == pytest.approx(4.0)
    # one pair at 1 m, one truth unmatched: ((1 + 5) / 2)^1 and ((1 + 25) / 2)^(1/2)
    assert ospa([[0, 0], [10, 0]], [[0, 1]], 5.0, 1.0) == pytest.approx(3.0)
    assert ospa([[0, 0], [10, 0]], [[0, 1]], 5.0, 2.0) == pytest.approx(math.sqrt(13.0))
    assert ospa([[0, 1]], [[0, 0], [10, 0]], 5.0, 2.0) == pytest.approx(math.sqrt(13.0))
    assert ospa(np.zeros((0, 2)), [], 5.0, 2.0) == 0.0
    assert ospa([], [[1, 2], [3, 4]], 5.0, 2.0) == 5.0
    assert ospa([[1, 2]], [], 5.0, 1.0) == 5.0


def test_gospa_hand_computed():
    parts = gospa([[0, 0], [10, 0]], [[0, 1]], 5.0, 2.0)
    assert parts.distance == pytest.approx(math.sqrt(1.0 + 25.0 / 2.0))
    assert (parts.localisation, parts.missed, parts.false) == (pytest.approx(1.0), 1, 0)
    assert parts.assignment.tolist() == [[0, 0]]
    # a pair at or beyond the cut-off is one missed plus one false: (25/2 * 2)^(1/2) = c
    for gap in (5.0, 6.0):
        far = gospa([[0, 0]], [[gap, 0]], 5.0, 2.0)
        assert (far.distance, far.localisation, far.missed, far.false) == (pytest.approx(5.0), 0.0, 1, 1)
        assert far.assignment.shape == (0, 2)
    crossed = gospa([[0, 0], [10, 0]], [[9, 0], [1, 0]], 5.0, 2.0)
    assert sorted(crossed.assignment.tolist()) == [[0, 1], [1, 0]]
    assert crossed.distance == pytest.approx(math.sqrt(2.0))
    empty = gospa([], [], 5.0, 2.0)
    assert (empty.distance, empty.missed, empty.false, empty.assignment.shape) == (0.0, 0, 0, (0, 2))
    assert gospa([[0, 0], [1, 1], [2, 2]], [], 4.0, 2.0).distance == pytest.approx(math.sqrt(16 / 2 * 3))
    assert gospa([[0, 0]], [[3, 4]], 10.0, 1.0).distance == pytest.approx(5.0)


@given(point_sets, point_sets, cutoffs, orders)
def test_gospa_and_ospa_match_brute_force(x, y, c, p):
    assert gospa(x, y, c, p).distance == pytest.approx(_brute_gospa(x, y, c, p), abs=1e-9)
    assert ospa(x, y, c, p) == pytest.approx(_brute_ospa(x, y, c, p), abs=1e-9)


@given(point_sets, point_sets, cutoffs, orders)
def test_gospa_parts_bounds_and_relation_to_ospa(x, y, c, p):
    parts = gospa(x, y, c, p)
    n, m = len(x), len(y)
    assert parts.distance**p == pytest.approx(parts.localisation + c**p / 2 * (parts.missed + parts.false))
    k = len(parts.assignment)
    assert (parts.missed, parts.false) == (n - k, m - k)
    if k:
        rows, cols = parts.assignment.T
        assert len(set(rows)) == len(set(cols)) == k
        assert np.all(np.linalg.norm(x[rows] - y[cols], axis=1) < c)
    assert 0.0 <= ospa(x, y, c, p) <= c
    assert parts.distance <= c * ((n + m) / 2) ** (1 / p) + 1e-9
    assert parts.distance**p == pytest.approx(max(n, m) * ospa(x, y, c, p) ** p - c**p / 2 * abs(n - m), abs=1e-9)


@given(point_sets, point_sets, cutoffs, orders)
def test_identity_and_symmetry(x, y, c, p):
    for metric in (ospa, lambda a, b, c, p: gospa(a, b, c, p).distance):
        assert metric(x, x, c, p) == 0.0
        assert metric(x, y, c, p) == pytest.approx(metric(y, x, c, p), abs=1e-12)
        same = sorted(map(tuple, x)) == sorted(map(tuple, y))
        assert (metric(x, y, c, p) == 0.0) == same


@given(point_sets, point_sets, point_sets, cutoffs, orders)
def test_triangle_inequality(x, y, z, c, p):
    assert ospa(x, z, c, p) <= ospa(x, y, c, p) + ospa(y, z, c, p) + 1e-9
    assert gospa(x, z, c, p).distance <= gospa(x, y, c, p).distance + gospa(y, z, c, p).distance + 1e-9


def test_series_are_per_step_and_check_lengths():
    truths = [[[0, 0]], [[0, 0], [10, 0]], []]
    tracks = [[[3, 4]], [[0, 1]], [[1, 1]]]
    np.testing.assert_allclose(ospa_series(truths, tracks, 5.0, 2.0), [5.0, math.sqrt(13.0), 5.0])
    np.testing.assert_allclose(gospa_series(truths, tracks, 5.0, 2.0),
                               [5.0, math.sqrt(13.5), math.sqrt(12.5)])
    with pytest.raises(ValueError, match="track_xy_list"):
        ospa_series(truths, tracks[:2], 5.0, 2.0)


@pytest.mark.parametrize("call, message", [
    (lambda: ospa([[0, 0, 0]], [], 5.0, 2.0), "truth_xy"),
    (lambda: gospa([], [[0, np.nan]], 5.0, 2.0), "track_xy"),
    (lambda: ospa([], [], 0.0, 2.0), "cutoff"),
    (lambda: gospa([], [], 5.0, 0.5), "order"),
])
def test_bad_input_is_named(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _history(steps):
    """Label-metric arguments from per-step (truths {id: xy}, tracks [(id, xy, confirmed)])."""
    out = ([], [], [], [], [])
    for truths, tracks in steps:
        out[0].append(np.array(list(truths), dtype=int))
        out[1].append(np.array(list(truths.values()), dtype=float).reshape(-1, 2))
        out[2].append(np.array([t[0] for t in tracks], dtype=int))
        out[3].append(np.array([t[1] for t in tracks], dtype=float).reshape(-1, 2))
        out[4].append(np.array([t[2] for t in tracks], dtype=bool))
    return out


def _run(steps, burn_in=20, cutoff=5.0):
    return label_metrics(*_history(steps), cutoff=cutoff, burn_in=burn_in)


def _at(k, speed=1.0, offset=0.0):
    return (speed * k, offset)


FAR = (1.0e4, 1.0e4)


def test_perfect_tracking():
    result = _run([({1: _at(k), 2: _at(k, offset=50)}, [(10, _at(k), True), (11, _at(k, offset=50), True)])
                   for k in range(100)])
    assert result.tracked_fraction == {1: 1.0, 2: 1.0}
    assert (result.worst_tracked_fraction, result.swaps, result.track_swaps, result.false_tracks) == (
        1.0, {1: 0, 2: 0}, 0, 0)


def test_a_switch_is_counted_once_and_the_own_track_is_the_most_matched():
    # evaluated steps 20..99: track 10 on 20..69 (50), track 11 on 70..99 (30)
    result = _run([({1: _at(k)}, [(10 if k < 70 else 11, _at(k), True)]) for k in range(100)])
    assert result.tracked_fraction == {1: pytest.approx(50 / 80)}
    assert (result.swaps, result.track_swaps, result.false_tracks) == ({1: 1}, 1, 0)


def test_two_targets_exchanging_tracks_is_one_swap_each():
    def step(k):
        a, b = (10, 11) if k < 60 else (11, 10)
        return {1: _at(k), 2: _at(k, offset=20)}, [(a, _at(k), True), (b, _at(k, offset=20), True)]

    result = _run([step(k) for k in range(100)])
    assert result.swaps == {1: 1, 2: 1} and result.track_swaps == 2
    assert result.tracked_fraction == {1: pytest.approx(40 / 80), 2: pytest.approx(40 / 80)}


def test_lost_and_reacquired_same_id_is_no_swap_but_costs_its_fraction():
    # track 10 drifts beyond the cut-off on steps 40..49, then is back on the target
    steps = [({1: _at(k)}, [(10, FAR if 40 <= k < 50 else _at(k), True)]) for k in range(100)]
    result = _run(steps)
    assert result.tracked_fraction == {1: pytest.approx(70 / 80)}
    assert result.swaps == {1: 0}
    assert result.false_tracks == 0  # unmatched on 10 of its 100 confirmed steps
    # a new id after the gap is one swap: the unmatched steps between do not hide the change
    steps = [({1: _at(k)}, [] if 40 <= k < 50 else [(10 if k < 40 else 12, _at(k), True)]) for k in range(100)]
    assert _run(steps).swaps == {1: 1}


def test_a_lost_target_and_a_never_tracked_one():
    steps = [({1: _at(k), 2: _at(k, offset=50)}, [(10, _at(k), True)] if k < 60 else []) for k in range(100)]
    result = _run(steps)
    assert result.tracked_fraction == {1: pytest.approx(40 / 80), 2: 0.0}
    assert result.worst_tracked_fraction == 0.0
    assert result.swaps == {1: 0, 2: 0}


def test_false_tracks_count_confirmed_ids_unmatched_on_more_than_half_their_steps():
    def step(k):
        tracks = [(10, _at(k), True), (20, FAR, True), (21, FAR, False)]  # 20 false; 21 tentative, ignored
        tracks.append((22, _at(k, offset=30) if k % 2 else FAR, True))  # matched on exactly half: not false
        if k < 30:
            tracks.append((23, _at(k, offset=60) if k < 10 else FAR, True))  # matched on 10 of 30: false
        return {1: _at(k), 2: _at(k, offset=30), 3: _at(k, offset=60)}, tracks

    result = _run([step(k) for k in range(100)])
    assert result.false_tracks == 2
    assert result.tracked_fraction[1] == 1.0


def test_only_confirmed_tracks_match_and_burn_in_excludes_short_lives():
    steps = [({1: _at(k)}, [(10, _at(k), False)]) for k in range(30)]
    assert _run(steps).tracked_fraction == {1: 0.0}
    # target 2 lives 15 steps, all inside its burn-in; target 3 is born at step 25, evaluated from its step 45
    steps = [({**({2: _at(k, offset=9)} if k < 15 else {}), **({3: _at(k, offset=40)} if k >= 25 else {})},
              [(31, _at(k, offset=40), True)] if k >= 50 else []) for k in range(60)]
    result = _run(steps)
    assert result.tracked_fraction == {3: pytest.approx(10 / 15)}
    assert label_metrics([], [], [], [], [], cutoff=5.0).worst_tracked_fraction == 1.0


def test_label_metrics_bad_input_is_named():
    truth_ids, truth_xy, track_ids, track_xy, confirmed = _history([({1: (0, 0)}, [(10, (0, 0), True)])] * 3)
    with pytest.raises(ValueError, match="one entry per step"):
        label_metrics(truth_ids, truth_xy, track_ids[:2], track_xy, confirmed, cutoff=5.0)
    with pytest.raises(ValueError, match=r"track_ids\[0\] repeats"):
        label_metrics(truth_ids, truth_xy, [np.array([10, 10])] * 3, [np.zeros((2, 2))] * 3,
                      [np.ones(2, bool)] * 3, cutoff=5.0)
    with pytest.raises(ValueError, match=r"track_confirmed\[0\]"):
        label_metrics(truth_ids, truth_xy, track_ids, track_xy, [np.ones(2, bool)] * 3, cutoff=5.0)
