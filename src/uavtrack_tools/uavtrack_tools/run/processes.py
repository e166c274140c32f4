"""Child processes of a run: start each node in its own session, stop them all, leave nothing behind.

``stop_all`` sends SIGINT (rclpy shuts down cleanly and removes its Fast DDS
shared-memory segments), waits, then SIGKILLs whatever is left. A killed process
cannot remove its segments, so ``remove_orphan_segments`` deletes the Fast DDS
files in /dev/shm that appeared during the run, or are older than a few seconds,
and whose lock no live process holds (see ``shm``). Every child is bound to this
process (``uavtrack_msgs_py.parent``): it gets SIGTERM when this one dies.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_msgs_py.parent import child_environment
from uavtrack_tools.ros.shm import fastdds_files, remove_orphans_since, remove_stale_orphans


@dataclass
class PreviousProcess:
    """An earlier process of a respawned child: how it ended, and after which step."""

    pid: int | None
    exit_code: int | None
    after_step: int


@dataclass
class Child:
    """One node process and where its output goes."""

    name: str
    argv: list[str]
    log_path: Path
    #: the UAV indices it hosts (empty: the sim, the base or a tool)
    uavs: list[int] = field(default_factory=list)
    #: its own environment variables, over the run's (a secure profile, a start gate, a --kill step)
    env: dict[str, str] = field(default_factory=dict)
    #: its command line as first planned (a respawn adds a resume params file to a copy of it)
    planned_argv: list[str] = field(default_factory=list)
    previous: list[PreviousProcess] = field(default_factory=list)
    process: subprocess.Popen | None = None
    started_at: float = 0.0
    killed: bool = False
    restarts: int = 0

    def __post_init__(self) -> None:
        self.planned_argv = self.planned_argv or list(self.argv)

    def start(self, env: dict) -> None:
        """Start it with ``env`` plus its own variables, bound to this process: it ends when this one
        dies, however (``uavtrack_msgs_py.parent``; call from the main thread)."""
        env = child_environment({**env, **self.env})
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, "ab")
        try:
            self.process = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL, stdout=log,
                                            stderr=subprocess.STDOUT, env=env, start_new_session=True)
        finally:
            log.close()
        self.started_at = time.monotonic()

    def has_logged(self) -> bool:
        """Whether the process has written a ROS log line: its node exists, and with it its rclpy context
        and DDS participant."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return False
        return any(f"[{level}] [" in text for level in ("INFO", "WARN", "ERROR"))

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process else None

    def poll(self) -> int | None:
        return None if self.process is None else self.process.poll()

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                pass


def stop_all(children: list[Child], grace: float = 3.0) -> None:
    """SIGINT every live child, wait up to ``grace`` s, then SIGKILL the rest and reap them."""
    for child in children:
        child.signal(signal.SIGINT)
    deadline = time.monotonic() + grace
    for child in children:
        if child.process is None:
            continue
        try:
            child.process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.signal(signal.SIGKILL)
            child.killed = True
    for child in children:
        if child.process is not None:
            try:
                child.process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass


def shm_snapshot() -> set:
    """The Fast DDS files in /dev/shm now (compare with ``remove_orphan_segments``)."""
    return fastdds_files()


def remove_orphan_segments(before: set) -> list[str]:
    """Delete the Fast DDS files created since ``before`` whose lock no live process holds, and this
    user's older ones that nobody holds either (an earlier run's, whose launcher was killed)."""
    return [p.name for p in [*remove_orphans_since(before), *remove_stale_orphans()]]
