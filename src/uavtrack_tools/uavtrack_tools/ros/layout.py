"""The fleet layout: which process hosts which UAV node (every process is one DDS participant)."""

from __future__ import annotations

import math
import os


def usable_cores() -> int:
    """The CPUs this process may run on (its affinity mask; ``os.cpu_count`` where there is none)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def default_uav_processes(n_uavs: int, cores: int | None = None) -> int:
    """One process per UAV for teams of up to 4; beyond, one fleet process per usable core (``cores``,
    default ``usable_cores()``) and at least one per 32 UAVs, at most N: the UAVs of a lockstep step fly in
    parallel on every core, while every further process is one more DDS participant for start-up, memory and
    the lockstep chain to pay for (2 cores, N = 64: 31 steps/s with 2 fleet processes, 17 with 1)."""
    if n_uavs <= 4:
        return n_uavs
    return min(n_uavs, max(usable_cores() if cores is None else cores, math.ceil(n_uavs / 32)))


def uav_groups(n_uavs: int, processes: int) -> list[list[int]]:
    """UAV indices 0..N-1 in ``processes`` contiguous blocks whose sizes differ by at most one."""
    bounds = [round(j * n_uavs / processes) for j in range(processes + 1)]
    return [list(range(bounds[j], bounds[j + 1])) for j in range(processes)]


def process_names(n_uavs: int, uav_processes: int | None = None) -> list[str]:
    """The node processes of a graph: sim, base_station, uav1..uavN or fleet1..fleetK."""
    k = default_uav_processes(n_uavs) if uav_processes is None else uav_processes
    uavs = [f"uav{i + 1}" for i in range(n_uavs)] if k == n_uavs else [f"fleet{j + 1}" for j in range(k)]
    return ["sim", "base_station", *uavs]
