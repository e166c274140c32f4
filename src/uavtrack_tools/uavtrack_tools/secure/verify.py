"""Check that a process really runs on TCP only: no UDP socket, no Fast DDS shared memory.

Fast DDS falls back to its default transports (UDP and shared memory) without failing when it
cannot parse a profile, and rmw_fastrtps adds them with LOCALHOST discovery: a secure run checks
every process of the graph once it has matched (Linux ``/proc``; elsewhere the check is skipped).
"""

from __future__ import annotations

import os
from pathlib import Path


def socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def transport_usage(pid: int) -> dict[str, int]:
    """How many of ``pid``'s sockets are UDP and TCP (IPv4 and IPv6), and how many Fast DDS
    shared-memory mappings (``/dev/shm/fastrtps_*``) it has."""
    mine = socket_inodes(pid)
    counts = {}
    for proto in ("udp", "udp6", "tcp", "tcp6"):
        lines = Path(f"/proc/{pid}/net/{proto}").read_text().splitlines()[1:]
        counts[proto] = sum(1 for line in lines if line.split()[9] in mine)
    counts["shm"] = sum(1 for line in Path(f"/proc/{pid}/maps").read_text().splitlines()
                        if "/dev/shm/fastrtps" in line)
    return counts


def not_tcp_only(processes: dict[str, int]) -> list[str]:
    """``name -> pid``: a line for each live process that uses UDP or shared memory (empty: all TCP only,
    or no /proc to look in)."""
    if not Path("/proc/self/net/udp").exists():
        return []
    problems = []
    for name, pid in processes.items():
        try:
            use = transport_usage(pid)
        except (FileNotFoundError, ProcessLookupError):
            continue          # it has exited: the supervisor deals with that
        if use["udp"] or use["udp6"] or use["shm"]:
            problems.append(f"{name} (pid {pid}) has {use['udp'] + use['udp6']} UDP sockets and {use['shm']} "
                            f"shared-memory mappings")
    return problems
