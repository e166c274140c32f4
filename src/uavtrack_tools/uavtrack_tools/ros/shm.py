"""Remove the Fast DDS shared-memory files a SIGKILLed process of ours left in /dev/shm.

Fast DDS holds an ``flock`` on ``<segment>_el`` while a segment or port is alive. A file the
killed process had mapped whose lock is now free is a zombie; other processes' live
segments stay locked and are never touched. A process that died with its launcher (a SIGKILLed
``run_system`` leaves its own) is cleaned up by the next run: ``remove_stale_orphans`` takes this
user's zombies older than a few seconds (a younger file may be one whose lock is not taken yet).
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

SHM = Path("/dev/shm")


def mapped_fastdds_files(pid: int) -> set[Path]:
    """The /dev/shm/fastrtps_* files process ``pid`` has mapped (call before killing it)."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return set()
    return {Path(line.split()[-1]) for line in maps.splitlines()
            if line.split() and line.split()[-1].startswith(str(SHM / "fastrtps_"))}


def remove_zombies(paths: set[Path]) -> list[Path]:
    """Unlink each path (with its ``_el`` lock and ``sem.*_mutex``) whose lock nobody holds."""
    removed = []
    for path in paths:
        lock_path = path.with_name(path.name + "_el")
        if not lock_path.exists():
            continue
        fd = os.open(lock_path, os.O_RDWR)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # alive: somebody else owns it
            for victim in (path, lock_path, SHM / f"sem.{path.name}_mutex"):
                try:
                    victim.unlink()
                    removed.append(victim)
                except FileNotFoundError:
                    pass
        finally:
            os.close(fd)
    return removed


def fastdds_files() -> set[Path]:
    """Every Fast DDS segment or port file in /dev/shm (not their ``_el`` locks or semaphores)."""
    try:
        return {p for p in SHM.iterdir()
                if p.name.startswith("fastrtps_") and not p.name.endswith("_el")}
    except OSError:
        return set()


def remove_orphans_since(before: set[Path]) -> list[Path]:
    """Remove the Fast DDS files created since the snapshot ``before`` that no live process holds."""
    return remove_zombies(fastdds_files() - before)


#: seconds a Fast DDS file must exist before an unlocked one counts as a zombie of an earlier run (a
#: participant creates its segment, then its ``_el`` lock, then takes it)
STALE_AFTER_S = 10.0


def remove_stale_orphans(min_age_s: float = STALE_AFTER_S) -> list[Path]:
    """Remove this user's Fast DDS files older than ``min_age_s`` that no live process holds: what
    processes of earlier runs that died without cleaning up left behind."""
    now, uid, stale = time.time(), os.getuid(), set()
    for path in fastdds_files():
        try:
            info = path.with_name(path.name + "_el").stat()
        except OSError:
            continue
        if info.st_uid == uid and now - info.st_mtime > min_age_s:
            stale.add(path)
    return remove_zombies(stale)
