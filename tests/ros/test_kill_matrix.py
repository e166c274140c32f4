"""The kill matrix (docs/architecture.md, "When a node dies"): the cells no other module covers. A process
killed mid-run, at start-up or while the run shuts down: the run survives or stops with its reason, never
hangs, leaves no process behind, and its bag is closed (or says it was not). The other cells' tests are
named in the table."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from tests.ros.helpers import (
    FIRST_PROGRESS,
    KillOnStart,
    find_child,
    run_system,
    start_run_system,
    summary,
    wait_for_line,
)
from tests.ros.test_orphans import children_of, kill_all, wait_gone


def bag_info(bag) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "bag", "info", str(bag)],
                          capture_output=True, text=True, timeout=120)


def test_a_sim_killed_mid_run_without_respawn_stops_the_run_naming_it(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--steps", "60", "--kill", "sim@30", timeout=180)
    assert proc.returncode == 1, proc.stderr
    s = summary(out)
    assert not s["complete"] and s["failed_node"] == "sim" and "node sim" in s["reason"], s["reason"]
    assert bag_info(out / "bag").returncode == 0            # stopped cleanly: the bag is closed


def test_the_orchestrator_killed_during_start_up_takes_its_children(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--steps", "40")
    children: list[int] = []
    try:
        killer = KillOnStart(out, "uavtrack_base.node", timeout=120)   # the last child: every one has started
        killer.thread.join(timeout=121)
        children = children_of(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        assert wait_gone(children) == []
    finally:
        kill_all(children)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("module", ["uavtrack_sim.node", "uavtrack_uav.node", "uavtrack_base.node"])
def test_a_node_killed_while_the_run_shuts_down_leaves_a_complete_run(ros_env, tmp_path, module):
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--steps", "30", quiet=False)
    try:
        wait_for_line(proc, "progress: 30/30", 180)       # the last estimate is in: the shutdown begins
        pid = find_child(out, module)
        if pid is not None:
            os.kill(pid, signal.SIGKILL)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 30
    assert bag_info(out / "bag").returncode == 0


def test_the_live_process_killed_mid_run_leaves_the_run_going(ros_env, tmp_path):
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--steps", "150", "--live", str(port), "--no-record", quiet=False)
    try:
        wait_for_line(proc, FIRST_PROGRESS, 180)
        lives = [c for c in children_of(proc.pid) if b"\0live\0" in open(f"/proc/{c}/cmdline", "rb").read()]
        assert len(lives) == 1, lives
        pid = lives[0]
        os.kill(pid, signal.SIGKILL)
        code = proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0
    s = summary(out)
    assert s["complete"] and s["live"]["exit_code"] == -signal.SIGKILL, s["live"]
