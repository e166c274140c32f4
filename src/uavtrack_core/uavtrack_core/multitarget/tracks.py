"""The track table: each track's filter, its status and the rules that confirm and delete it.

A track is *tentative* until it has had echoes in ``confirm_hits`` of its last ``confirm_window`` steps (M of N),
then *confirmed*. A tentative track that has not been confirmed within ``confirm_window`` steps of its birth
is dropped; a confirmed one is deleted after ``delete_misses`` steps in a row without an echo. Two tracks
whose state estimates agree (``d^2 = dx^T (P_a + P_b)^-1 dx`` below the chi-square 4-dof 99% point) are one:
the younger goes. Ids are never reused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: chi2_4^-1(0.99): two tracks this close in state are duplicates
DUPLICATE_GATE = 13.28


@dataclass
class Track:
    id: int
    state: np.ndarray
    covariance: np.ndarray
    confirmed: bool
    born: int                                  # the step it was born at
    hits: list = field(default_factory=list)   # per step since birth: had an echo
    misses: int = 0                            # steps in a row without an echo


class TrackTable:
    """The tracks and the next id."""

    def __init__(self, targets):
        self.settings = targets
        self.tracks: list[Track] = []
        self.next_id = 0

    def add(self, state, covariance, confirmed: bool, step: int) -> Track:
        track = Track(self.next_id, np.asarray(state, dtype=float), np.asarray(covariance, dtype=float),
                      confirmed, step)
        self.next_id += 1
        self.tracks.append(track)
        return track

    def record(self, track: Track, hit: bool) -> None:
        """One step of a track's history: confirm it (M of N) or count a miss."""
        track.hits.append(bool(hit))
        track.misses = 0 if hit else track.misses + 1
        if not track.confirmed and sum(track.hits[-self.settings.confirm_window:]) >= self.settings.confirm_hits:
            track.confirmed = True

    def prune(self) -> list[int]:
        """Drop the tracks the rules delete and the younger of duplicates; their ids."""
        s = self.settings
        gone = {t.id for t in self.tracks
                if (t.confirmed and t.misses >= s.delete_misses)
                or (not t.confirmed and len(t.hits) >= s.confirm_window)}
        alive = [t for t in self.tracks if t.id not in gone]
        close = _close_pairs(alive)
        for i, j in zip(*np.nonzero(np.triu(close, 1))):
            a, b = alive[i], alive[j]
            if a.id not in gone and b.id not in gone:
                gone.add(_younger(a, b).id)
        self.tracks = [t for t in self.tracks if t.id not in gone]
        return sorted(gone)

    def weights(self, tentative_weight: float) -> np.ndarray:
        return np.array([1.0 if t.confirmed else tentative_weight for t in self.tracks])


def _close_pairs(tracks: list[Track]) -> np.ndarray:
    """(T, T): ``dx^T (P_a + P_b)^-1 dx < DUPLICATE_GATE`` over the whole state (position and velocity: two
    targets that cross are in one place with two velocities, and stay two tracks)."""
    count = len(tracks)
    if count < 2:
        return np.zeros((count, count), dtype=bool)
    x = np.array([t.state for t in tracks])
    p = np.array([t.covariance for t in tracks])
    d = x[:, None, :] - x[None, :, :]
    s = p[:, None] + p[None, :] + 1e-9 * np.eye(4)
    with np.errstate(invalid="ignore"):
        d2 = (d * np.linalg.solve(s, d[..., None])[..., 0]).sum(axis=-1)
    return np.isfinite(d2) & (d2 < DUPLICATE_GATE)


def _younger(a: Track, b: Track) -> Track:
    """The track to drop of two duplicates: the tentative one, else the younger (the later id on a tie)."""
    if a.confirmed != b.confirmed:
        return b if a.confirmed else a
    return b if (b.born, b.id) > (a.born, a.id) else a
