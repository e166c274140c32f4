"""Who hears whom in a step: the topology of ``team.links`` and the losses of ``faults.link_loss_probability``.

``adjacency[i, j]`` is True when UAV i hears UAV j (never itself): ``full`` every pair, ``ring`` the
pairs ``j = i +- 1 (mod N)``, ``range`` the pairs at most ``team.comm_range`` apart at the UAVs'
positions at the start of the step. A link is directed as far as losses go: the receiver i draws
one uniform number per sender j and step from its own stream (LINKS, i), all N of them whatever the
topology, and the step's messages from j are lost when it is below the loss probability. One draw
covers every message of the step on that link (records and intents): a link is up or down for a step.
A link outage (``faults.link_outage_*``) takes every link to and from one UAV down for some steps.

Catch-up (``team.catch_up``): a UAV that hears a peer again after missing it for m steps resends, in
its next packet, every record it holds of those m steps (at most ``team.history_steps``); the receivers
fuse what they lack late (re-filtering) and count the rest as duplicates. With an outage on both sides
the isolated UAV gets the team's records of the outage and the team gets its own: once it is shorter
than the history, everyone ends up with the same records again, so the same estimate.
"""

from __future__ import annotations

import numpy as np

from .. import random_streams


def adjacency(links: str, positions: np.ndarray, comm_range: float) -> np.ndarray:
    """(N, N) bool, ``[i, j]``: i hears j (the diagonal is False)."""
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    if links == "full":
        out = np.ones((n, n), dtype=bool)
    elif links == "ring":
        index = np.arange(n)
        gap = np.abs(index[:, None] - index[None, :])
        out = (gap == 1) | (gap == n - 1)
    elif links == "range":
        d = positions[:, None, :] - positions[None, :, :]
        out = np.hypot(d[..., 0], d[..., 1]) <= comm_range
    else:
        raise ValueError(f"unknown team.links {links!r}: full, ring or range")
    np.fill_diagonal(out, False)
    return out


class LinkLoss:
    """Receiver ``index``'s losses: ``lost()`` draws the step's (N,) losses of its incoming links."""

    def __init__(self, probability: float, seed: int, index: int, n_uavs: int):
        self.probability = float(probability)
        self.n = int(n_uavs)
        self.rng = random_streams.stream(seed, random_streams.LINKS, index)

    def lost(self) -> np.ndarray:
        """(N,) bool, ``[j]``: the link from j loses this step's messages."""
        return self.rng.random(self.n) < self.probability

    def skip(self, steps: int) -> None:
        """Draw and drop the losses of ``steps`` steps (a UAV that was down): later steps keep their draws."""
        if steps > 0:
            self.rng.random(self.n * steps)


def heard(adjacent: np.ndarray, losses: list) -> np.ndarray:
    """The step's ``[i, j]`` = i hears j and the link did not lose it (one ``LinkLoss.lost()`` per receiver)."""
    return adjacent & ~np.stack([loss.lost() for loss in losses])


def isolate(adjacent: np.ndarray, uav: int | None) -> np.ndarray:
    """``adjacent`` without the links to and from ``uav`` (None: unchanged)."""
    if uav is None:
        return adjacent
    out = adjacent.copy()
    out[uav, :] = False
    out[:, uav] = False
    return out


class Gaps:
    """One UAV's steps since it last heard each peer (``missed``), for catch-up."""

    def __init__(self, n_uavs: int, window: int):
        self.since = np.zeros(int(n_uavs), dtype=int)
        self.window = int(window)

    def resend_steps(self, hears: np.ndarray) -> int:
        """Record the step's ``hears`` (N,) bool; the number m of steps before it whose records to resend:
        the longest gap of a peer heard again (at most the history), 0 for none."""
        back = self.since[hears]
        m = int(min(back.max(), self.window)) if back.size else 0
        self.since[hears] = 0
        self.since[~hears] += 1
        return m


def catch_up_records(fusion, k: int, m: int) -> list:
    """The records ``fusion`` holds of steps k - m .. k - 1, by step and sender: what it resends in step k."""
    return [fusion.records[s][j] for s in range(k - m, k) for j in sorted(fusion.records.get(s, {}))]
