"""The machine's processes as /proc shows them (Linux): each one's parent, state, CPU time and resident
memory, for the benchmarks' samplers and the checks that a run's processes are gone."""

from __future__ import annotations

import os
from dataclasses import dataclass

TICKS = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


@dataclass(frozen=True)
class ProcessStat:
    """One process: its parent, its state letter (``Z``: a zombie), user + system CPU seconds, RSS bytes."""

    ppid: int
    state: str
    cpu_s: float
    rss: int


def process_stat(pid: int) -> ProcessStat | None:
    """``/proc/PID/stat`` (fields 3, 4, 14 + 15, 24), or None for a process that is gone."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return ProcessStat(int(fields[1]), fields[0], (int(fields[11]) + int(fields[12])) / TICKS,
                       int(fields[21]) * PAGE)


def process_table() -> dict[int, ProcessStat]:
    """Every process that could be read: pid -> its stat."""
    table = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (stat := process_stat(int(entry))) is not None:
            table[int(entry)] = stat
    return table


def descendants(root: int, table: dict[int, ProcessStat] | None = None) -> dict[int, ProcessStat]:
    """The processes whose chain of parents reaches ``root`` (not ``root`` itself)."""
    table = process_table() if table is None else table
    found = {}
    for pid, stat in table.items():
        ancestor = stat.ppid
        while ancestor not in (0, 1, root) and ancestor in table:
            ancestor = table[ancestor].ppid
        if ancestor == root and pid != root:
            found[pid] = stat
    return found


def live_children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``, zombies left out."""
    return sorted(child for child, stat in process_table().items() if stat.ppid == pid and stat.state != "Z")


def command_line(pid: int) -> list[str] | None:
    """``/proc/PID/cmdline`` as its arguments, or None for a process that is gone."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as handle:
            return handle.read().decode(errors="replace").split("\0")
    except OSError:
        return None
