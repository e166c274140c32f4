"""Which heading a UAV turns towards for a step (ROS-free).

* A command for the step: that command (the turn limit then clamps it, counted by
  ``UavAgent.fly``). A non-finite command is ignored: the UAV holds its heading
  (``HOLD``), counted by the node.
* No command for the step (realtime; the base is late or dead): the newest command
  received, while fewer than ``uav.failsafe_steps`` consecutive steps have lacked one.
* Command-loss failsafe: from the ``failsafe_steps``-th consecutive step without a
  command on, the UAV *orbits*: its heading grows by its turn limit C every step, a
  counter-clockwise circle of radius ``V dt / (2 sin(C / 2))`` (19.3 m at V = 10 m/s,
  dt = 1 s, C = 30 deg) about where it lost the base, until a command arrives.
"""

from __future__ import annotations

import math

HOLD = None  #: stored in place of a non-finite command: hold the current heading


def step_heading(current: float, command, has_command: bool, latest, missed: int,
                 failsafe_steps: int, turn_limit: float) -> tuple[float, int, str]:
    """``(heading to turn towards, consecutive steps without a command, mode)``.

    mode: ``"command"``, ``"hold"`` (the command was non-finite), ``"late"`` (the newest
    older command) or ``"failsafe"`` (orbit).
    """
    if has_command:
        if command is HOLD or not math.isfinite(command):
            return current, 0, "hold"
        return float(command), 0, "command"
    missed += 1
    if missed >= failsafe_steps:
        return _wrap(current + turn_limit), missed, "failsafe"
    if latest is None or not math.isfinite(latest):
        return current, missed, "late"
    return float(latest), missed, "late"


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
