"""The faults of a run, as summary.json lists them: ``{step, kind, node, action}`` entries.

Fed by the orchestrator (a node died, was killed on request, respawned) and by
/diagnostics: the base's filter status (boundary drops per reason, NIS-gated
UAVs, step timeouts, covariance repairs, divergence), its link statuses (a UAV
going stale, reporting again) and the UAVs' own ``uavN: flight`` statuses
(clamped, ignored, refused and duplicate commands, failsafe, injected faults). A counter that grows
becomes one entry per step it grew in.
"""

from __future__ import annotations

from collections import Counter

from uavtrack_msgs_py import diagnostics

MAX_ENTRIES = 2000

BASE_COUNTERS = {
    "timeouts_total": ("step_timeout", "step closed without the missing UAVs"),
    "covariance_repairs_total": ("covariance_repaired", "symmetrised, eigenvalues floored"),
    "rejected_malformed_total": ("malformed_input", "dropped at the base's boundary"),
    "rejected_nonfinite_total": ("nonfinite_input", "dropped at the base's boundary"),
    "rejected_frame_total": ("wrong_frame", "dropped at the base's boundary"),
    "rejected_past_total": ("stamp_in_past", "dropped at the base's boundary"),
    "rejected_future_total": ("stamp_in_future", "dropped at the base's boundary"),
    "rejected_range_total": ("impossible_range", "dropped at the base's boundary"),
}
UAV_COUNTERS = {
    "clamped_commands": ("command_clamped", "clamped to the turn limit"),
    "ignored_commands": ("nonfinite_command", "ignored; heading held"),
    "malformed_commands": ("malformed_input", "bytes that are not a heading command: dropped"),
    "refused_commands": ("command_refused", "not for a step still to fly: dropped"),
    "duplicate_commands": ("command_duplicate", "a second command for the same step: the later one is flown"),
    "failsafe_engagements": ("command_loss", "failsafe: orbiting at the turn limit"),
    "unmeasured_steps": ("truth_lost", "flown without measuring: its truth was no longer in the history"),
    "injected_outlier": ("injected_outlier", "injected (test fault)"),
    "injected_nan": ("injected_nan", "injected (test fault)"),
    "injected_dropout": ("injected_dropout", "injected (test fault)"),
}


class FaultLog:
    def __init__(self, n_uavs: int, dt: float):
        self.n, self.dt = n_uavs, dt
        self.entries: list[dict] = []
        self.counts: Counter = Counter()
        self.last: dict[tuple[str, str], int] = {}
        self.stale = [False] * n_uavs
        self.diverging = False
        self.gated_steps: dict[int, list[int]] = {}   # UAV index -> steps its pair was gated
        self.last_used = [-1] * n_uavs                 # UAV index -> last step its measurement was used

    def add(self, step: int, kind: str, node: str, action: str, **extra) -> None:
        self.counts[kind] += 1
        if len(self.entries) < MAX_ENTRIES:
            self.entries.append({"step": int(step), "kind": kind, "node": node, "action": action, **extra})

    def _grew(self, node: str, key: str, value: str | None) -> int:
        if value is None:
            return 0
        new = int(float(value))
        old = self.last.get((node, key), 0)
        self.last[(node, key)] = max(old, new)
        return max(new - old, 0)

    def on_report(self, report: diagnostics.Report) -> None:
        k = report.step(self.dt)
        values = report.values.get(diagnostics.FILTER_STATUS)
        if values is not None and k > 0:
            self._on_filter(k, values, report)
        for i in range(self.n):
            uav = report.values.get(diagnostics.uav_status_name(i))
            if uav is not None:
                node = f"uav{i + 1}"
                for key, (kind, action) in UAV_COUNTERS.items():
                    for _ in range(self._grew(node, key, uav.get(key))):
                        self.add(k, kind, node, action)

    def _on_filter(self, k: int, values: dict, report: diagnostics.Report) -> None:
        for key, (kind, action) in BASE_COUNTERS.items():
            grew = self._grew("base_station", key, values.get(key))
            if grew:
                nodes = [item.split(":")[0] for item in values.get("rejected_this_step", "").split(",") if item]
                node = ",".join(sorted(set(nodes))) if key.startswith("rejected_") and nodes else "base_station"
                for _ in range(grew):
                    self.add(k, kind, node, action)
        for g in [int(v) for v in values.get("gated_uavs", "").split(",") if v]:
            self.gated_steps.setdefault(g - 1, []).append(k)
            self.add(k, "outlier_gated", f"uav{g}", "rejected by the NIS gate")
        for u in [int(v) for v in values.get("used_uavs", "").split(",") if v]:
            self.last_used[u - 1] = max(self.last_used[u - 1], k)
        diverging = values.get("diverging") == "1"
        if diverging != self.diverging:
            self.diverging = diverging
            self.add(k, "filter_diverging" if diverging else "filter_consistent", "base_station",
                     "reported in diagnostics (level ERROR)" if diverging else "reported in diagnostics")
        for i in range(self.n):
            level = report.levels.get(diagnostics.link_status_name(i))
            if level is None:           # the base sends a link's status on a change and at its rate only
                continue
            stale = level == diagnostics.STALE
            if stale != self.stale[i]:
                self.stale[i] = stale
                self.add(k, "uav_stale" if stale else "uav_rejoined", f"uav{i + 1}",
                         "tracking with the remaining UAVs" if stale else "its measurements are used again")

    def summary(self) -> dict:
        return {"faults": self.entries, "fault_counts": dict(sorted(self.counts.items())),
                "faults_truncated": sum(self.counts.values()) > len(self.entries),
                "gated_steps": {f"uav{i + 1}": steps for i, steps in sorted(self.gated_steps.items())},
                "uav_last_used_step": {f"uav{i + 1}": k for i, k in enumerate(self.last_used)}}
