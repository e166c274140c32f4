"""A decentralized team's run rebuilt from its messages (``TeamCollector``), as ``monitor.RunCollector``
rebuilds the centralized one, and its figures (``team_figures``).

Per step and UAV: the UAV's own estimate (``/uavN/estimate``) with its full covariance and counters (its
``uavN: team`` status on /diagnostics), its odometry; the truth; the traffic on the peer topics
(``/uavN/peer``, ``/uavN/intent``: messages, serialized bytes and payload bytes, by the step they carry).
Step k is complete once every UAV that is up has sent its estimate of k, or once the sim has published
the truth of step k + 1 (it closed step k without a UAV that fell silent). A UAV that dies is ``down``
(``mark_down``, by the supervisor) until an estimate of its new process arrives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavtrack_core.decentralized.fusion import RECORD_BYTES
from uavtrack_core.decentralized.metrics import estimate_figures
from uavtrack_core.decentralized.planning import INTENT_BYTES
from uavtrack_msgs_py import conversions, diagnostics, peers, topics
from uavtrack_msgs_py.cdr import CdrError

#: the counters of a UAV's ``uavN: team`` status that summary.json reports per UAV (its last status's)
COUNTERS = ("fused", "fused_late", "duplicates", "stale", "early", "malformed", "timeouts", "missed", "late_intents",
            "behind_steps")


@dataclass
class TeamView:
    """What ``plots.plot_team_run`` draws: the collected arrays of steps 0..T."""

    controller: str
    seed: int
    dt: float
    truth: np.ndarray
    estimates: np.ndarray
    uav_positions: np.ndarray


class TeamCollector:
    """Per-step, per-UAV arrays of a decentralized run, filled message by message."""

    team = True
    multi = False

    def __init__(self, scenario, controller: str, seed: int):
        self.scenario, self.controller, self.seed = scenario, controller, seed
        n, t = scenario.n_uavs, scenario.steps
        self.n, self.dt = n, scenario.dt
        self.truth = np.full((t + 1, 4), np.nan)
        self.estimates = np.full((t + 1, n, 4), np.nan)
        self.covariances = np.full((t + 1, n, 4, 4), np.nan)
        self.positions = np.full((t + 1, n, 2), np.nan)
        self.headings = np.full((t + 1, n), np.nan)
        self.has_estimate = np.zeros((t + 1, n), dtype=bool)
        self.peer_messages = np.zeros(t + 2, dtype=int)
        self.peer_bytes = np.zeros(t + 2, dtype=int)
        self.payload_bytes = np.zeros(t + 2, dtype=int)
        self.counters: dict[int, dict[str, int]] = {}
        self.peers_heard = np.full((t + 1, n), np.nan)
        self.down: set[int] = set()
        self.estimates_received = 0
        self.last_estimate_step = -1
        self._contiguous = -1
        self._deferred: list[tuple[str, bytes]] = []
        self.raw_handlers = {topics.TARGET_TRUTH: self.on_truth_data}
        for i in range(n):
            self.raw_handlers[topics.uav_topic(i, topics.UAV_ODOM)] = \
                lambda d, i=i: self._store_odometry(i, *conversions.uav_state_from_cdr(d, self.dt))
            self.raw_handlers[topics.uav_topic(i, topics.UAV_ESTIMATE)] = lambda d, i=i: self.on_estimate_data(i, d)
            self.raw_handlers[topics.uav_topic(i, topics.UAV_PEER)] = self._count_packet
            self.raw_handlers[topics.uav_topic(i, topics.UAV_INTENT)] = self._count_intent
        #: every topic the run is rebuilt from (a bag's analysis reads these), serialized messages in
        self.handlers = {**self.raw_handlers, topics.DIAGNOSTICS: self.on_report_data}

    # ------------------------------------------------------------------ messages in
    def feed(self, topic: str, data: bytes) -> None:
        """Take one serialized message of ``topic`` (a bag's; other topics and malformed bytes are ignored)."""
        handler = self.handlers.get(topic)
        if handler is not None:
            try:
                handler(data)
            except CdrError:
                pass

    def on_report_data(self, data: bytes) -> None:
        self.on_report(diagnostics.report_from_cdr(data))

    def defer(self, topic: str, data: bytes) -> None:
        """Take one serialized message, read at once: a team's messages are few per step and small."""
        try:
            self.raw_handlers[topic](data)
        except CdrError:
            pass

    def sync(self) -> None:
        """Nothing waits to be read (``defer`` reads at once); ``RunCollector``'s interface."""

    def on_truth_data(self, data: bytes) -> None:
        try:
            self._store_truth(*conversions.truth_from_cdr(data, self.dt))
        except CdrError:
            pass

    def _store_truth(self, state, k: int) -> None:
        if self._valid(k):
            self.truth[k] = state
            self._advance()

    def on_estimate_data(self, index: int, data: bytes) -> None:
        """A serialized ``/uavN/estimate``; malformed bytes are skipped."""
        try:
            self._store_estimate(index, *conversions.estimate_from_cdr(data, self.dt))
        except CdrError:
            pass

    def _store_estimate(self, index: int, state, blocks, k: int) -> None:
        if not self._valid(k):
            return
        self.estimates[k, index] = state
        if not np.isfinite(self.covariances[k, index, 0, 0]):   # the status's full covariance comes first or later
            self.covariances[k, index] = blocks
        self.has_estimate[k, index] = True
        self.down.discard(index)
        self.estimates_received += 1
        self.last_estimate_step = max(self.last_estimate_step, k)
        self._advance()

    def _store_odometry(self, index: int, position, heading, k: int) -> None:
        if self._valid(k):
            self.positions[k, index] = position
            self.headings[k, index] = heading

    def _count(self, k: int, size: int, payload: int) -> None:
        if 0 <= k <= self.scenario.steps + 1:
            self.peer_messages[k] += 1
            self.peer_bytes[k] += size
            self.payload_bytes[k] += payload

    def _count_packet(self, data: bytes) -> None:
        records, k = peers.records_from_cdr(data, self.dt)
        self._count(k, len(data), len(records) * RECORD_BYTES)

    def _count_intent(self, data: bytes) -> None:
        self._count(peers.intent_from_cdr(data).step, len(data), INTENT_BYTES)

    def on_report(self, report: diagnostics.Report) -> None:
        """The ``uavN: team`` statuses of one /diagnostics array: each UAV's full covariance and counters."""
        for i in range(self.n):
            values = report.values.get(diagnostics.team_status_name(i))
            if values is None:
                continue
            k = int(values.get("step", report.step(self.dt)))
            if not self._valid(k):
                continue
            if "state_covariance" in values:
                self.covariances[k, i] = diagnostics.covariance_from_text(values["state_covariance"])
            if "peers_heard" in values:
                self.peers_heard[k, i] = float(values["peers_heard"])
            if k >= self.counters.get(i, {}).get("step", -1):
                self.counters[i] = {"step": k, **{c: int(values[c]) for c in COUNTERS if c in values}}

    # ------------------------------------------------------------------ the run's progress
    def _valid(self, k: int) -> bool:
        return 0 <= k <= self.scenario.steps

    def mark_down(self, indices) -> None:
        """UAVs whose process died: steps close without them until their next estimate."""
        self.down.update(indices)
        self._advance()

    def _advance(self) -> None:
        t = self.scenario.steps
        while self._contiguous < t:
            k = self._contiguous + 1
            up = [i for i in range(self.n) if i not in self.down]
            closed_by_sim = k < t and np.isfinite(self.truth[k + 1, 0])
            if not (closed_by_sim or (up and self.has_estimate[k, up].all())):
                return
            self._contiguous = k

    @property
    def steps_completed(self) -> int:
        """The last step k such that every step 0..k is complete (the module docstring); -1: none yet."""
        return self._contiguous

    def last_odometry_step(self, i: int) -> int:
        have = np.flatnonzero(np.isfinite(self.headings[:, i]))
        return int(have[-1]) if have.size else -1

    def steps_without_estimate(self, steps: int | None = None) -> list[int]:
        """The steps 0..``steps`` without any UAV's estimate."""
        t = self.steps_completed if steps is None else steps
        return [int(k) for k in np.flatnonzero(~self.has_estimate[:t + 1].any(axis=1))]

    def view(self, steps: int | None = None) -> TeamView:
        t = self.steps_completed if steps is None else steps
        return TeamView(self.controller, self.seed, self.dt, self.truth[:t + 1].copy(),
                        self.estimates[:t + 1].copy(), self.positions[:t + 1].copy())


def team_figures(scenario, collector: TeamCollector) -> dict:
    """summary.json's figures of a decentralized run (``decentralized.metrics``): the worst UAV's RMSE and
    final error, each UAV's RMSE and mean NEES over the steps it estimated, the spread between the UAVs'
    estimates, the peer topics' traffic per step, each UAV's last counters."""
    t = max(collector.steps_completed, 0)
    figures = {"architecture": "decentralized", "links": scenario.team.links, "steps_completed": t,
               "position_rmse": None, "final_position_error": None, "nees_mean": None, "pcrlb_mean": None}
    if t < 1:
        return figures
    sl = slice(0, t + 1)
    estimates = np.where(collector.has_estimate[sl, :, None], collector.estimates[sl], np.nan)
    figures.update(estimate_figures(collector.truth[sl], estimates, collector.covariances[sl],
                                    scenario.divergence_threshold))
    per_uav = [v for v in figures["per_uav_nees_mean"] if v is not None]
    figures["nees_mean"] = float(np.mean(per_uav)) if per_uav else None     # the UAVs' mean
    steps = slice(1, t + 1)
    figures["peer_messages_per_step"] = float(np.mean(collector.peer_messages[steps]))
    figures["peer_bytes_per_step"] = float(np.mean(collector.peer_bytes[steps]))
    figures["peer_payload_bytes_per_step"] = float(np.mean(collector.payload_bytes[steps]))
    heard = collector.peers_heard[steps]
    if np.isfinite(heard).any():
        figures["links_heard_fraction"] = float(np.nanmean(heard) / max(1, collector.n - 1))
    figures["estimates_missing"] = {f"uav{i + 1}": int(np.sum(~collector.has_estimate[sl, i]))
                                    for i in range(collector.n) if not collector.has_estimate[sl, i].all()}
    for name in COUNTERS:
        figures[f"per_uav_{name}"] = [collector.counters.get(i, {}).get(name) for i in range(collector.n)]
    return figures

