"""Step <-> stamp. Step k happens at simulated time ``k dt``; every message of step k carries it."""

from __future__ import annotations

from builtin_interfaces.msg import Time


def step_nanoseconds(step: int, dt: float) -> int:
    """``round(k dt 1e9)``: the step's time in integer nanoseconds."""
    return int(round(step * dt * 1e9))


def step_stamp(step: int, dt: float) -> Time:
    """builtin_interfaces/Time of step ``k``."""
    ns = step_nanoseconds(step, dt)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_nanoseconds(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_step(stamp, dt: float) -> int:
    """The step a stamp names (nearest multiple of dt)."""
    return nanoseconds_step(stamp_nanoseconds(stamp), dt)


def nanoseconds_step(nanoseconds: int, dt: float) -> int:
    """The step a time in integer nanoseconds names (nearest multiple of dt)."""
    return int(round(nanoseconds / (dt * 1e9)))
