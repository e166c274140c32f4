"""Nothing outlives its launcher: the orchestrator killed (SIGKILL) or hung up on (SIGHUP) takes every node
process with it; a process bound with ``UAVTRACK_PARENT_PID`` ends with its parent, one started by hand
does not."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests.ros.helpers import FIRST_PROGRESS, pid_alive, start_run_system, summary, wait_for_line

from uavtrack_msgs_py.parent import PARENT_VARIABLE
from uavtrack_tools.ros.procfs import live_children

#: a generous deadline for a loaded machine (the goal, 2 s, is measured by scripts/stress_orphans.py)
GONE_DEADLINE_S = 30.0


def children_of(pid: int) -> list[int]:
    """The live processes whose parent is ``pid``."""
    return live_children(pid)


def wait_gone(pids: list[int], deadline_s: float = GONE_DEADLINE_S) -> list[int]:
    """Wait until none of ``pids`` runs, or ``deadline_s``; those still running."""
    deadline = time.monotonic() + deadline_s
    while (left := [pid for pid in pids if pid_alive(pid)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def kill_all(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["SIGKILL", "SIGHUP"])
def test_the_nodes_end_with_their_orchestrator(ros_env, tmp_path, sig):
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--steps", "100000", quiet=False)
    children: list[int] = []
    try:
        wait_for_line(proc, FIRST_PROGRESS, 180)
        children = children_of(proc.pid)
        assert len(children) == 4, children          # sim, two UAVs, base
        os.kill(proc.pid, sig)
        assert wait_gone(children) == []
        code = proc.wait(timeout=60)
    finally:
        kill_all(children)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
        info = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "bag", "info", str(out / "bag")],
                              capture_output=True, text=True, timeout=120)
        assert info.returncode == 1 and "never closed" in info.stderr, info.stderr   # and says how to recover it
        return
    assert code == 130                               # stopped as by SIGTERM: the summary written, the bag closed
    result = summary(out)
    assert result["reason"] == "interrupted by SIGHUP"
    # the first progress line can come with 0 steps done: what is checked is the closing, not the count
    info = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "bag", "info", str(out / "bag")],
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "never closed" not in info.stdout + info.stderr, info.stdout + info.stderr


def spare_pids(pids: list[int]) -> list[int]:
    """Those of ``pids`` that are warm spares (held at a gate without a time-out: ``run.processes``)."""
    from uavtrack_msgs_py.runtime import START_AFTER_TIMEOUT_VARIABLE

    def environment(pid: int) -> bytes:
        try:
            return Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            return b""
    return [pid for pid in pids if f"{START_AFTER_TIMEOUT_VARIABLE}=inf".encode() in environment(pid).split(b"\0")]


def sockets_of(pid: int) -> list[str]:
    """The sockets ``pid`` holds open (a DDS participant holds its UDP ones)."""
    fds = Path(f"/proc/{pid}/fd")
    return [link for fd in fds.iterdir() if (link := os.readlink(fd)).startswith("socket:")]


def test_the_warm_spares_are_in_no_graph_and_end_with_their_orchestrator(ros_env, tmp_path):
    """With --respawn the sim and the base each have a warm spare: a process of their own, no DDS participant
    (no socket) and no node in the graph; it ends with the orchestrator like any child."""
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--steps", "100000", "--respawn", quiet=False)
    children: list[int] = []
    try:
        wait_for_line(proc, FIRST_PROGRESS, 180)
        children = children_of(proc.pid)
        spares = spare_pids(children)
        assert len(children) == 6 and len(spares) == 2, children          # sim, two UAVs, base, two spares
        assert {Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[2] for pid in spares} == {
            b"uavtrack_sim.node", b"uavtrack_base.node"}
        assert all(sockets_of(pid) == [] for pid in spares)
        assert all(sockets_of(pid) for pid in set(children) - set(spares))      # a node's participant has some
        nodes = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "node", "list"], env=ros_env,
                               capture_output=True, text=True, timeout=120)
        assert nodes.returncode == 0 and nodes.stdout.split().count("/base_station") == 1, nodes.stdout
        os.kill(proc.pid, signal.SIGKILL)
        assert wait_gone(children) == []
        proc.wait(timeout=60)
    finally:
        kill_all(children)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


BOUND_CHILD = """
import sys, time
from pathlib import Path
from uavtrack_msgs_py.parent import die_with_parent
die_with_parent()
Path(sys.argv[1]).write_text("ready")
time.sleep(120)
"""

#: starts BOUND_CHILD (argv: ready file, pid file, and "bind" to name itself in its environment), waits
#: until it is ready, and exits: the child's parent is gone
LAUNCHER = """
import os, subprocess, sys, time
from pathlib import Path
env = dict(os.environ)
if sys.argv[3] == "bind":
    env["UAVTRACK_PARENT_PID"] = str(os.getpid())
child = subprocess.Popen([sys.executable, "-c", sys.argv[4], sys.argv[1]], env=env, start_new_session=True)
Path(sys.argv[2]).write_text(str(child.pid))
deadline = time.monotonic() + 60
while not Path(sys.argv[1]).exists() and time.monotonic() < deadline:
    time.sleep(0.02)
"""


def launch_and_exit(tmp_path: Path, bind: bool) -> int:
    """Run LAUNCHER to its end; the pid of the child it left."""
    ready, pid_file = tmp_path / "ready", tmp_path / "pid"
    env = {k: v for k, v in os.environ.items() if k != PARENT_VARIABLE}
    subprocess.run([sys.executable, "-c", LAUNCHER, str(ready), str(pid_file), "bind" if bind else "no",
                    BOUND_CHILD], env=env, check=True, timeout=120)
    assert ready.exists()
    return int(pid_file.read_text())


def test_a_bound_child_ends_with_its_launcher(tmp_path):
    child = launch_and_exit(tmp_path, bind=True)
    left = wait_gone([child])
    kill_all(left)
    assert left == []


def test_a_process_started_by_hand_outlives_its_shell(tmp_path):
    child = launch_and_exit(tmp_path, bind=False)
    try:
        assert wait_gone([child], deadline_s=1.0) == [child]     # it still runs once its shell is gone
    finally:
        kill_all([child])


def test_a_child_whose_launcher_is_already_gone_exits(tmp_path):
    env = {**os.environ, PARENT_VARIABLE: "1"}        # its parent is the test, not pid 1
    done = subprocess.run([sys.executable, "-c", BOUND_CHILD, str(tmp_path / "ready")], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "is gone" in done.stderr
    assert not (tmp_path / "ready").exists()


def test_a_studys_local_cluster_ends_with_the_study(tmp_path):
    from tests.tools.test_study import UAVTRACK, parts, write_spec

    spec, out = write_spec(tmp_path / "spec.yaml", chunk=1, steps=200), tmp_path / "study"
    run = subprocess.Popen([*UAVTRACK, "study", "run", str(spec), "--out", str(out), "--workers", "2", "--quiet"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while not parts(out) and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert parts(out), "no task finished"
        workers = children_of(run.pid)
        assert len(workers) >= 2, workers                 # the two workers (and multiprocessing's tracker)
        run.kill()
        run.wait(timeout=30)
        assert wait_gone(workers) == []
    finally:
        kill_all(workers)
        if run.poll() is None:
            run.kill()
            run.wait()
