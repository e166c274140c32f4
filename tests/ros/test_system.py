"""The ROS 2 graph end to end through the orchestrator."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections import Counter

import numpy as np
import pytest

from uavtrack_msgs_py import topics
from uavtrack_tools.bag import iter_messages
from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment

from .helpers import (
    FIRST_PROGRESS,
    ROOT,
    assert_equals_offline,
    pid_alive,
    run_system,
    start_run_system,
    summary,
    wait_for_line,
)


def test_lockstep_equals_offline_simulation(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--steps", "120", "--seed", "3")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] is True and s["steps_completed"] == 120
    assert s["controller"] == "osa" and s["seed"] == 3 and s["uavs"] == 2
    for key in ("position_rmse", "final_position_error", "nees_mean", "wall_s", "real_time_factor"):
        assert np.isfinite(s[key]), key
    assert (out / "logs" / "base_station.log").read_text().count("finished") == 1
    assert_equals_offline(out, 120)


@pytest.mark.parametrize("extra", [("--uavs", "4", "--controller", "mem"), ("--controller", "none")],
                         ids=["n4-mem", "n2-none"])
def test_lockstep_other_fleets_and_controllers(ros_env, tmp_path, extra):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--steps", "100", "--seed", "1", *extra)
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    n = 4 if "4" in extra else 2
    assert s["complete"] and s["uavs"] == n
    assert_equals_offline(out, 100)
    # lossless from step 0: the base starts only once every publisher has matched the recorder
    counts = Counter(m.topic for m in iter_messages(out / "bag"))
    per_step = {topics.CLOCK: 101, topics.TARGET_TRUTH: 101, topics.TARGET_ESTIMATE: 101}
    for i in range(n):
        per_step.update({topics.uav_topic(i, topics.UAV_ODOM): 101, topics.uav_topic(i, topics.UAV_MEASUREMENT): 100,
                         topics.uav_topic(i, topics.UAV_CMD_HEADING): 100})
    assert {t: counts[t] for t in per_step} == per_step
    # markers for a viewer at system.marker_rate: the sim's and the base's, each with the first and last step
    assert 4 <= counts[topics.VISUALIZATION] <= 2 * 101


def test_realtime_completes_and_reports_late_and_missing(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "40")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["mode"] == "realtime" and s["steps_completed"] == 40
    assert s["final_position_error"] < 100.0
    assert isinstance(s["missing_measurements"], int) and isinstance(s["late_measurements"], int)
    assert "missing / late" in result.stdout


def test_sigint_stops_everything_within_5_s(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = start_run_system(ros_env, out, "--mode", "realtime", "--rate", "5", "--steps", "500", quiet=False)
    try:
        wait_for_line(proc, FIRST_PROGRESS, timeout=120)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        assert time.monotonic() - sent <= 5.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130
    s = summary(out)
    assert s["complete"] is False and "SIGINT" in s["reason"]
    assert 0 <= s["steps_completed"] < 500
    assert set(s["nodes"]) == {"sim", "uav1", "uav2", "base_station"}
    for name, node in s["nodes"].items():
        assert not pid_alive(node["pid"]), name
        assert (out / "logs" / f"{name}.log").stat().st_size > 0


def test_two_concurrent_runs_do_not_disturb_each_other(ros_env, tmp_path):
    with claim_domain_id() as other:
        env2 = isolated_environment(other.domain_id, ros_env)
        a = start_run_system(ros_env, tmp_path / "a", "--steps", "100", "--seed", "11")
        b = start_run_system(env2, tmp_path / "b", "--steps", "100", "--seed", "12", "--uavs", "3")
        try:
            out_a, _ = a.communicate(timeout=120)
            out_b, _ = b.communicate(timeout=120)
        finally:
            for p in (a, b):
                if p.poll() is None:
                    p.kill()
                    p.wait()
        assert a.returncode == 0, out_a
        assert b.returncode == 0, out_b
    assert summary(tmp_path / "a")["uavs"] == 2 and summary(tmp_path / "b")["uavs"] == 3
    assert_equals_offline(tmp_path / "a", 100)
    assert_equals_offline(tmp_path / "b", 100)


def test_nodes_started_by_hand_with_a_params_file(ros_env, tmp_path):
    params = tmp_path / "short.yaml"
    params.write_text("/**:\n  ros__parameters:\n    steps: 25\n    seed: 4\n    controller: mem\n")
    py = sys.executable
    ros = ["--ros-args", "--params-file", str(params), "-p", "autostart:=true"]   # no lifecycle manager
    commands = {
        "base": [py, "-m", "uavtrack_base.node", *ros],
        "uav1": [py, "-m", "uavtrack_uav.node", *ros, "-r", "__ns:=/uav1"],
        "uav2": [py, "-m", "uavtrack_uav.node", *ros, "-r", "__ns:=/uav2"],
        "sim": [py, "-m", "uavtrack_sim.node", *ros],
    }
    procs = {}
    try:
        for name, argv in commands.items():
            procs[name] = subprocess.Popen(argv, env=ros_env, cwd=ROOT, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, text=True)
        outputs = {}
        deadline = time.monotonic() + 120
        for name, p in procs.items():
            try:
                outputs[name] = p.communicate(timeout=max(1.0, deadline - time.monotonic()))[0]
            except subprocess.TimeoutExpired:
                for q in procs.values():
                    q.kill()
                logs = {n: q.communicate()[0] for n, q in procs.items() if n not in outputs}
                pytest.fail(f"{name} did not finish within 120 s; outputs: {logs}")
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    for name, p in procs.items():
        assert p.returncode == 0, f"{name}: {outputs[name]}"
    assert "base station finished: 25 steps" in outputs["base"]
    assert "sim finished after step 25" in outputs["sim"]
    assert "UAV 2 finished: 25 steps" in outputs["uav2"]
