"""Wall-clock rates of what a node reports for people rather than for the loop.

Markers are for a viewer, which draws a few frames a second; link statuses are read by a person or a
monitor, which needs a change at once and a heartbeat now and then (diagnostic_updater's 1 Hz). A
lockstep run makes hundreds of steps a wall second: drawing or reporting every one of them costs the
loop and the recorder and shows nobody anything more.
"""

from __future__ import annotations

import time


class WallRate:
    """At most ``rate`` events per wall second (``rate`` 0: every one): ``due()`` is True when the last
    event that was due lies 1 / rate wall seconds or more in the past."""

    def __init__(self, rate: float):
        self.period = 1.0 / rate if rate > 0 else 0.0
        self.next_due = float("-inf")

    def due(self, force: bool = False) -> bool:
        """Whether an event is due now (``force``: always, and the period starts again)."""
        now = time.monotonic()
        if force or now >= self.next_due:
            self.next_due = now + self.period
            return True
        return False
