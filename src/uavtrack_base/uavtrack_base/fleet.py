"""What the base knows of each UAV: its last reported state, and the commands sent since.

ROS-free. A UAV that has not reported for a step is placed by dead reckoning:
from its last reported state, each command sent since is flown as the UAV would
fly it (``limit_heading`` then ``fly``). ``live`` names the UAVs a lockstep
step waits for (a UAV that missed the previous step is not waited for). A UAV
``mark_absent`` (lost before the run started) is placed from its initial state
and not waited for until it reports.
"""

from __future__ import annotations

import numpy as np

from uavtrack_core.uav import fly, limit_heading

#: reports kept per UAV, at least this many steps behind its newest (at most twice as many reports): a
#: realtime base that falls behind its UAVs (seen: 5 steps, the base closing step 9 when the UAVs were at
#: 14) still finds the state of the step it closes
HISTORY_STEPS = 100


class FleetView:
    def __init__(self, n_uavs: int, speed: float, dt: float, turn_limit: float):
        self.n = n_uavs
        self.speed, self.dt, self.turn_limit = speed, dt, turn_limit
        self.reports: list[dict[int, tuple[np.ndarray, float]]] = [{} for _ in range(n_uavs)]
        self.last_step = [-1] * n_uavs
        self.commands: dict[int, np.ndarray] = {}
        self.absent: set[int] = set()

    def report(self, index: int, step: int, position: np.ndarray, heading: float) -> None:
        """UAV ``index`` reported its state after ``step``."""
        self.absent.discard(index)
        self.reports[index][step] = (position, heading)
        if step > self.last_step[index]:
            self.last_step[index] = step
        reports = self.reports[index]
        if len(reports) > 2 * HISTORY_STEPS:   # pruned once every HISTORY_STEPS reports, not scanned on each
            for old in [s for s in reports if s < self.last_step[index] - HISTORY_STEPS]:
                del reports[old]

    def mark_absent(self, index: int, position: np.ndarray, heading: float) -> None:
        """UAV ``index`` is lost before the run: its step-0 state is ``(position, heading)`` unless it
        reported one, and no step waits for it until it reports again."""
        if self.last_step[index] < 0:
            self.reports[index][0] = (np.asarray(position, dtype=float), float(heading))
            self.last_step[index] = 0
        self.absent.add(index)

    def reported(self, index: int, step: int) -> bool:
        return step in self.reports[index]

    def all_reported(self, step: int) -> bool:
        """Every UAV but the absent ones reported ``step``."""
        return all(step in r for i, r in enumerate(self.reports) if i not in self.absent)

    def sent(self, step: int, headings: np.ndarray) -> None:
        """The base commanded ``headings`` for ``step``."""
        self.commands[step] = np.asarray(headings, dtype=float)

    def state_at(self, index: int, step: int) -> tuple[np.ndarray, float]:
        """UAV ``index``'s position and heading after ``step``: reported, or dead-reckoned."""
        if step in self.reports[index]:
            return self.reports[index][step]
        last = self.last_step[index]
        if last < 0:
            raise LookupError(f"no state of UAV {index + 1} at or before step {step}")
        if last > step:  # reported later steps too: the newest kept report at or before step
            earlier = [s for s in self.reports[index] if s <= step]
            if not earlier:
                # the base lags its UAVs by more than the history kept: their oldest state kept is the
                # best there is (a crash of the base would be worse)
                return self.reports[index][min(self.reports[index])]
            last = max(earlier)
        position, heading = self.reports[index][last]
        for s in range(last + 1, step + 1):
            if s in self.commands:
                heading, _ = limit_heading(heading, float(self.commands[s][index]), self.turn_limit)
            position, _ = fly(position, heading, self.speed, self.dt)
        return position, heading

    def states_at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N, 2), headings (N,)) of every UAV after ``step``."""
        states = [self.state_at(i, step) for i in range(self.n)]
        return np.array([p for p, _ in states]), np.array([h for _, h in states])

    def live(self, step: int) -> list[int]:
        """UAVs the base waits for at ``step`` (lockstep): those that reported step - 1 or later.
        A UAV that missed a step, or is absent, is waited for no longer until it reports again."""
        return [i for i in range(self.n) if self.is_live(i, step)]

    def is_live(self, index: int, step: int) -> bool:
        """Whether UAV ``index`` is in ``live(step)``."""
        return self.last_step[index] >= step - 1 and index not in self.absent

    def staleness(self, index: int, step: int) -> int:
        """Steps since UAV ``index`` last reported (``step + 1`` if never)."""
        return step - self.last_step[index]
