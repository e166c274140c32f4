"""One UAV's EKF over the team's measurement records: each record fused exactly once, late ones by re-filtering.

A record is one UAV's ``(tau, f)`` of one step with the receiver's state at measurement time
(position, heading as it crosses the message boundary): everything the measurement's row of H needs.
Records travel with their sender and step, which name them: a record that arrives again (relayed by
another neighbour) is counted as a duplicate and never fused twice.

The filter keeps the posteriors of the last ``team.history_steps`` + 1 steps and the records of each
step. Closing step k fuses the step's records as one batch (sorted by sender: the centralized EKF's
update with the UAVs that reported, the same per-UAV NIS gate and covariance guard). A record of an
earlier step j >= k - W is fused late: it joins step j's batch and the filter re-runs j..k from the
stored posterior of j - 1, so the result is the estimate that would have been, had it arrived in time
(an exact out-of-sequence update). An older record is dropped (``stale``); a record of a step not
yet closed is dropped (``early``). A UAV that rejoins from another's posterior of step S (``resume``)
drops the records of steps <= S as stale. Counts are in ``Counts``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import ekf, gating
from ..agents import initial_estimate
from ..uav import heading_vector

#: A record on the wire: sender, step, tau, f, x, y, heading, each a float64
RECORD_FIELDS = ("sender", "step", "tau", "doppler", "x", "y", "heading")
RECORD_BYTES = 8 * len(RECORD_FIELDS)


@dataclass(frozen=True)
class Record:
    """UAV ``sender``'s measurement of ``step`` and where it was taken."""

    sender: int
    step: int
    tau: float      # bistatic range sum [m]
    doppler: float  # bistatic range rate [m/s]
    x: float        # receiver position at measurement time [m]
    y: float
    heading: float  # heading flown during the step [rad]

    @property
    def key(self) -> tuple[int, int]:
        return self.sender, self.step


@dataclass
class Counts:
    """What one UAV did with the records that reached it."""

    fused: int = 0             # records fused (each exactly once)
    late: int = 0              # of those, fused after their step by re-filtering
    duplicates: int = 0        # copies of records already held
    stale: int = 0             # records older than the history, dropped
    early: int = 0             # records of a step not closed yet, dropped
    refiltered_steps: int = 0  # steps re-run for late records


class Fusion:
    """UAV ``index``'s filter: ``predicted()`` for planning, ``advance(k, records)`` to close step k."""

    def __init__(self, scenario, seed: int, index: int):
        self.index = int(index)
        self.n = scenario.n_uavs
        self.transition, self.process_noise = scenario.transition, scenario.process_noise
        self.variances = scenario.measurement_variances
        self.speed = scenario.uav_speed
        self.gate = gating.gate_threshold(scenario.gate_probability)
        self.window = int(scenario.team.history_steps)
        self.step = 0
        self.posteriors = {0: initial_estimate(scenario, seed)}
        self.records: dict[int, dict[int, Record]] = {}
        self.gated: dict[int, int] = {}
        self.nis: dict[int, float] = {}
        self.counts = Counts()
        self.covariance_repairs = 0
        self.floor = 0      # records of steps <= floor are in the estimate it resumed from (``resume``)

    @property
    def state(self) -> np.ndarray:
        return self.posteriors[self.step][0]

    @property
    def covariance(self) -> np.ndarray:
        return self.posteriors[self.step][1]

    def holds(self, key: tuple[int, int]) -> bool:
        """Whether the record ``(sender, step)`` has been fused."""
        sender, step = key
        return sender in self.records.get(step, {})

    def predicted(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x-, P-)`` of the next step from the current posterior."""
        return ekf.predict(*self.posteriors[self.step], self.transition, self.process_noise)

    def advance(self, step: int, records) -> list[Record]:
        """Close ``step`` (the next one) with the records that reached the UAV by then, its own among
        them; returns the records fused for the first time (what it relays)."""
        if step != self.step + 1:
            raise ValueError(f"UAV {self.index}: step {step} closed after step {self.step}")
        new, earliest = [], step
        for record in records:
            if record.step > step:
                self.counts.early += 1
            elif record.step < step - self.window or record.step <= self.floor:
                self.counts.stale += 1
            elif self.holds(record.key):
                self.counts.duplicates += 1
            else:
                self.records.setdefault(record.step, {})[record.sender] = record
                new.append(record)
                if record.step < step:
                    self.counts.late += 1
                    earliest = min(earliest, record.step)
        for j in range(earliest, step + 1):
            self.posteriors[j] = self._update(j)
        self.counts.refiltered_steps += step - earliest
        self.counts.fused += len(new)
        self.step = step
        self._forget()
        return new

    def resume(self, step: int, state, covariance) -> None:
        """Start over from another UAV's posterior of ``step`` (a respawned UAV rejoining the team): the
        records of steps up to ``step`` are dropped as stale from now on, since that posterior may hold
        any of them; a record of a later step is fused as usual."""
        self.posteriors = {int(step): (np.array(state, dtype=float), np.array(covariance, dtype=float))}
        self.records, self.gated, self.nis = {}, {}, {}
        self.step = self.floor = int(step)

    def _forget(self) -> None:
        """Keep the posteriors from ``step - W`` and the records from ``step - W + 1`` on: what a record
        at most W steps late needs."""
        oldest = self.step - self.window
        for j in [j for j in self.posteriors if j < oldest]:
            del self.posteriors[j]
        for table in (self.records, self.gated, self.nis):
            for j in [j for j in table if j <= oldest]:
                del table[j]

    @property
    def gated_total(self) -> int:
        """Records the NIS gate rejected in the steps still held."""
        return sum(self.gated.values())

    def _update(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of step j from the posterior of j - 1 and step j's records (``Tracker.update``'s
        arithmetic: per-UAV gate, the EKF over the UAVs that reported, the covariance guard)."""
        state_pred, cov_pred = ekf.predict(*self.posteriors[j - 1], self.transition, self.process_noise)
        table = self.records.get(j, {})
        senders = sorted(table)
        n = self.n
        z, positions, headings = np.full(2 * n, np.nan), np.full((n, 2), np.nan), np.full(n, np.nan)
        for i in senders:
            r = table[i]
            z[i], z[n + i] = r.tau, r.doppler
            positions[i] = r.x, r.y
            headings[i] = r.heading
        velocities = self.speed * heading_vector(headings)
        used = None if len(senders) == n else np.array(senders, dtype=int)
        self.gated[j] = 0
        if self.gate < np.inf and senders:
            offered = np.arange(n) if used is None else used
            pair = gating.pair_nis(state_pred, cov_pred, z, positions, velocities, self.variances, offered)
            accepted, rejected = gating.split_by_gate(offered, pair, self.gate)
            if rejected.size:
                used = accepted
                self.gated[j] = int(rejected.size)
        result = ekf.update(state_pred, cov_pred, z, positions, velocities, self.variances, used)
        self.nis[j] = result.nis
        covariance, repaired = gating.guard_covariance(result.covariance)
        self.covariance_repairs += int(repaired)
        return result.state, covariance
