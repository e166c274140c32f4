"""Child processes of a run: start each node in its own session, stop them all, leave nothing behind.

``stop_all`` sends SIGINT (rclpy shuts down cleanly and removes its Fast DDS
shared-memory segments), waits, then SIGKILLs whatever is left. A killed process
cannot remove its segments, so ``remove_orphan_segments`` deletes the Fast DDS
files in /dev/shm that appeared during the run, or are older than a few seconds,
and whose lock no live process holds (see ``shm``). Every child is bound to this
process (``uavtrack_msgs_py.parent``): it gets SIGTERM when this one dies.

A *warm spare* (``Child.start_spare``) is a child's next process started ahead of need: Python, the
modules and the type supports loaded, then held at a start gate before ``rclpy.init``
(``uavtrack_msgs_py.runtime.wait_for_start_gate``, without a time-out), so it has no DDS participant
and is in no ROS graph. ``Child.start`` opens its gate instead of starting a process, when its command
is the one asked for: the start-up the respawn waits for is then the node's own, not the interpreter's.
A spare is bound to this process like any child and stopped with its child.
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
    #: the warm spare (``start_spare``), its command line and its gate file
    spare: subprocess.Popen | None = None
    spare_argv: list[str] = field(default_factory=list)
    spare_gate: Path | None = None
    #: whether the running process was a warm spare
    from_spare: bool = False

    def __post_init__(self) -> None:
        self.planned_argv = self.planned_argv or list(self.argv)

    def start(self, env: dict) -> None:
        """Start it with ``env`` plus its own variables, bound to this process: it ends when this one
        dies, however (``uavtrack_msgs_py.parent``; call from the main thread). A live warm spare with
        the same command line is let through its gate instead."""
        spare, self.spare = self.spare, None
        self.from_spare = spare is not None and spare.poll() is None and self.spare_argv == self.argv
        if self.from_spare:
            self.spare_gate.touch()
            self.process = spare
        else:
            if spare is not None:         # another command line, or it died: not this child's process
                stop_process(spare)
            self.process = self._popen(self.argv, env, {})
        self.started_at = time.monotonic()

    def start_spare(self, env: dict, argv: list[str], gate: Path) -> None:
        """Start ``argv`` as this child's warm spare, held at the gate file ``gate`` (which must not exist)
        until ``start`` promotes it; without this child's ``--kill`` fault (a respawn is not armed)."""
        from uavtrack_msgs_py.runtime import (
            KILL_AFTER_STEP_VARIABLE,
            START_AFTER_TIMEOUT_VARIABLE,
            START_AFTER_VARIABLE,
        )

        gate.parent.mkdir(parents=True, exist_ok=True)
        gate.unlink(missing_ok=True)
        own = {k: v for k, v in self.env.items() if k != KILL_AFTER_STEP_VARIABLE}
        self.spare = self._popen(argv, env, {**own, START_AFTER_VARIABLE: str(gate),
                                             START_AFTER_TIMEOUT_VARIABLE: "inf"}, own_env=False)
        self.spare_argv, self.spare_gate = list(argv), gate

    def _popen(self, argv: list[str], env: dict, extra: dict, own_env: bool = True) -> subprocess.Popen:
        env = child_environment({**env, **(self.env if own_env else {}), **extra})
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path, "ab")
        try:
            return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)
        finally:
            log.close()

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


def stop_process(process: subprocess.Popen, grace: float = 2.0) -> None:
    """SIGINT ``process``'s group, SIGKILL it after ``grace`` s; reaped either way."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        if process.poll() is None:
            try:
                os.killpg(process.pid, sig)
            except ProcessLookupError:
                pass
        try:
            process.wait(timeout=grace)
            return
        except subprocess.TimeoutExpired:
            continue


def stop_all(children: list[Child], grace: float = 3.0) -> None:
    """Stop every child's warm spare; SIGINT every live child, wait up to ``grace`` s, then SIGKILL the rest
    and reap them."""
    for child in children:
        if child.spare is not None:
            stop_process(child.spare)
            child.spare = None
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
