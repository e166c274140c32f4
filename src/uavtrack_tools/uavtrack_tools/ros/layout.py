"""The fleet layout: which process hosts which UAV node (every process is one DDS participant)."""

from __future__ import annotations

import math


def default_uav_processes(n_uavs: int) -> int:
    """One process per UAV for small teams; beyond 4 UAVs, fleet processes of up to 32 UAVs each
    (every process is a DDS participant: start-up, memory and the lockstep chain grow with their count)."""
    return n_uavs if n_uavs <= 4 else math.ceil(n_uavs / 32)


def uav_groups(n_uavs: int, processes: int) -> list[list[int]]:
    """UAV indices 0..N-1 in ``processes`` contiguous blocks whose sizes differ by at most one."""
    bounds = [round(j * n_uavs / processes) for j in range(processes + 1)]
    return [list(range(bounds[j], bounds[j + 1])) for j in range(processes)]


def process_names(n_uavs: int, uav_processes: int | None = None) -> list[str]:
    """The node processes of a graph: sim, base_station, uav1..uavN or fleet1..fleetK."""
    k = default_uav_processes(n_uavs) if uav_processes is None else uav_processes
    uavs = [f"uav{i + 1}" for i in range(n_uavs)] if k == n_uavs else [f"fleet{j + 1}" for j in range(k)]
    return ["sim", "base_station", *uavs]
