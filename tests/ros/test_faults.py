"""Issue 5: the graph keeps tracking through faults and refuses bad input.

Each test runs scripts/run_system.py as a subprocess on its own ROS domain
(``ros_env``); run_system stops every node it started. Faults are injected with
``--kill NODE@STEP`` and the ``faults.*`` scenario parameters; the fault-free
reference of a seed is the offline simulation, which a fault-free lockstep run
equals bit for bit.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uavtrack_core.metrics import run_summary
from uavtrack_core.scenario import load_scenario, with_formation
from uavtrack_core.simulation import simulate
from uavtrack_uav.faults import planned_faults

from .helpers import KillOnStart, bag_estimates, offline_estimates, pid_alive, start_run_system

ROOT = Path(__file__).resolve().parents[2]
RUN_SYSTEM = ROOT / "scripts" / "run_system.py"


def run_system(env, out: Path, *args, timeout=150.0):
    return subprocess.run([sys.executable, str(RUN_SYSTEM), "--domain-id", env["ROS_DOMAIN_ID"], "--out", str(out),
                           "--quiet", "--no-plots", *args], env=env, capture_output=True, text=True, timeout=timeout)


def summary_of(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def write_config(path: Path, text: str) -> Path:
    path.write_text("/**:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in text.strip().splitlines()))
    return path


def bag_steps(out: Path, topic: str) -> list[int]:
    """The steps of ``topic``'s messages in the run's bag (from their header stamps)."""
    from uavtrack_msgs_py.stamps import stamp_step
    from uavtrack_tools.bag import read_bag

    return [stamp_step(m.message.header.stamp, 1.0) for m in read_bag(out / "bag", topics=[topic])]


def faults_of(summary, kind):
    return [f for f in summary["faults"] if f["kind"] == kind]


def test_a_dead_uav_is_tracked_without_and_marked_stale(ros_env, tmp_path):
    out = tmp_path / "run"
    # 4 UAVs: the 3 left track well (offline, a loss at any step in 95..149: final error <= 16 m); with
    # 3 UAVs, the 2 left lose the target for some loss steps
    proc = run_system(ros_env, out, "--uavs", "4", "--steps", "300", "--kill", "uav2@100")
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["complete"] and s["steps_completed"] == 300
    died = faults_of(s, "node_died")
    assert [(f["node"], f["exit_code"]) for f in died] == [("uav2", -9)]
    assert s["nodes"]["uav2"]["exit_code"] == -9
    # the process killed itself before flying step 101, however fast the loop ran: step 100 is its last
    # report and its last use, and it is stale within 2 steps of it
    (killed,) = faults_of(s, "killed_on_request")
    assert (killed["node"], killed["step"]) == ("uav2", 100)
    assert "fault injection: SIGKILL after step 100" in (out / "logs" / "uav2.log").read_text()
    assert s["uav_last_used_step"]["uav2"] == max(bag_steps(out, "/uav2/odom")) == 100
    assert 100 < s["stale_uavs"]["uav2"] <= 102
    assert [f["node"] for f in faults_of(s, "uav_stale")] == ["uav2"]
    assert s["uav_last_used_step"]["uav1"] == s["uav_last_used_step"]["uav3"] == s["uav_last_used_step"]["uav4"] == 300
    clean = simulate(with_formation(load_scenario(), 4), steps=300, seed=0).position_errors()[-1]
    assert s["final_position_error"] < 3 * clean
    assert "UAV 2 is stale" in (out / "logs" / "base_station.log").read_text()


def test_a_respawned_uav_rejoins_and_lockstep_waits_for_it(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--uavs", "3", "--steps", "300", "--kill", "uav2@100", "--respawn")
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["complete"]
    (died,) = faults_of(s, "node_died")
    assert died["node"] == "uav2" and "respawned" in died["action"]
    assert s["nodes"]["uav2"]["restarts"] == 1 and s["nodes"]["uav2"]["exit_code"] == 0
    log = (out / "logs" / "uav2.log").read_text()
    assert "resuming after step 100" in log     # it killed itself before flying step 101
    assert "UAV 2 is being respawned: waiting for it" in (out / "logs" / "base_station.log").read_text()
    # lockstep waited for the restart (however long it took), so no step was closed without uav2 ...
    assert "step_timeout" not in s["fault_counts"] and "uav_stale" not in s["fault_counts"]
    assert s["uav_last_used_step"]["uav2"] == 300
    # ... and the resumed UAV continued exactly where it left off: the run is the fault-free one
    estimates = bag_estimates(out)
    ros = np.array([estimates[k] for k in range(301)])
    assert np.max(np.abs(ros - offline_estimates(out))) <= 1e-6


def test_a_uav_killed_during_start_up_is_dropped_and_the_run_completes(ros_env, tmp_path):
    out = tmp_path / "run"
    killer = KillOnStart(out, "__ns:=/uav2")
    proc = run_system(ros_env, out, "--uavs", "3", "--steps", "120", "--seed", "5")
    pid = killer.join()
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["complete"] and s["steps_completed"] == 120
    (died,) = faults_of(s, "node_died")
    assert (died["node"], died["exit_code"], died["pid"], died["during_startup"]) == ("uav2", -9, pid, True)
    assert "during start-up" in proc.stderr and "uav2" in proc.stderr
    # the base started without it and never waited for it: no step timeout
    assert "step_timeout" not in s["fault_counts"]
    assert s["uav_last_used_step"]["uav1"] == s["uav_last_used_step"]["uav3"] == 120
    assert s["uav_last_used_step"]["uav2"] < 0
    assert "UAV 2 is absent" in (out / "logs" / "base_station.log").read_text()
    assert s["bag_message_counts"].get("/uav2/measurement", 0) == 0
    assert sorted(bag_estimates(out)) == list(range(121))


def test_a_uav_killed_during_start_up_is_respawned_and_the_run_equals_offline(ros_env, tmp_path):
    out = tmp_path / "run"
    killer = KillOnStart(out, "__ns:=/uav2")
    proc = run_system(ros_env, out, "--uavs", "3", "--steps", "120", "--seed", "5", "--respawn")
    pid = killer.join()
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    assert s["complete"] and s["nodes"]["uav2"]["restarts"] == 1
    (died,) = faults_of(s, "node_died")
    assert died["pid"] == pid and died["during_startup"] and "respawned" in died["action"]
    # restarted before step 0 from the scenario's own initial state: the run is the fault-free one
    estimates = bag_estimates(out)
    ros = np.array([estimates[k] for k in range(121)])
    assert np.max(np.abs(ros - offline_estimates(out))) <= 1e-6


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize("node, module", [("sim", "uavtrack_sim.node"), ("base_station", "uavtrack_base.node")])
def test_a_sim_or_base_killed_during_start_up_fails_the_run_at_once(ros_env, tmp_path, node, module, mode):
    out = tmp_path / "run"
    killer = KillOnStart(out, module)
    started = time.monotonic()
    proc = run_system(ros_env, out, "--steps", "50", "--mode", mode, "--rate", "10", "--startup-timeout", "120")
    pid = killer.join()
    # failed on the death, not at the start-up timeout (120 s)
    assert time.monotonic() - started < 60
    assert proc.returncode == 1, proc.stderr
    assert f"node {node} (pid {pid}) exited with code -9 during start-up" in proc.stderr
    s = summary_of(out)
    assert not s["complete"] and s["failed_node"] == node and s["steps_completed"] == 0
    for name, child in s["nodes"].items():
        assert not pid_alive(child["pid"]), name


def test_a_dead_base_makes_the_uavs_orbit_and_the_run_incomplete(ros_env, tmp_path):
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "60",
                      "--kill", "base_station@20")
    assert proc.returncode == 1, proc.stderr
    s = summary_of(out)
    assert not s["complete"] and s["failed_node"] == "base_station"
    assert "base_station" in proc.stderr
    sc = load_scenario()
    log = (out / "logs" / "uav1.log").read_text()
    assert "command-loss failsafe engaged" in log
    engaged = int(log.split("command-loss failsafe engaged")[0].rsplit("step ", 1)[1].split(":")[0])
    headings = {}
    for m in read_bag(out / "bag", topics=["/uav1/odom"]):
        _pos, heading, k = conversions.uav_state_from_message(m.message, sc.dt)
        headings[k] = heading
    flown = sorted(k for k in headings if k >= engaged)
    assert len(flown) >= 10
    for a, b in zip(flown, flown[1:]):
        assert b == a + 1
        turn = (headings[b] - headings[a] + math.pi) % (2 * math.pi) - math.pi
        assert turn == pytest.approx(sc.turn_limit, abs=1e-9)   # orbit at the turn limit


def test_outliers_are_gated_and_cost_little(ros_env, tmp_path):
    sc = load_scenario()
    config = write_config(tmp_path / "outliers.yaml", "faults:\n  outlier_probability: 0.05\n  outlier_sigmas: 50.0")
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(config), "--steps", "300")
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    faulty = load_scenario(config)
    injected = {(i, k) for i in range(sc.n_uavs) for k, kind in planned_faults(
        faulty.faults, np.sqrt([sc.delay_variance, sc.doppler_variance]), 0, i, 300).items() if kind == "outlier"}
    assert len(injected) >= 15
    rejected = {(int(u[3:]) - 1, k) for u, steps in s["gated_steps"].items() for k in steps}
    rejected |= {(int(f["node"][3:]) - 1, f["step"]) for f in faults_of(s, "impossible_range")}
    assert len(injected & rejected) >= 0.95 * len(injected)
    clean = run_summary(simulate(sc, steps=300, seed=0), sc)["position_rmse"]
    assert s["position_rmse"] <= 1.2 * clean


def test_nan_measurements_never_reach_the_filter(ros_env, tmp_path):
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    sc = load_scenario()
    config = write_config(tmp_path / "nan.yaml", "faults:\n  nan_probability: 0.05")
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(config), "--steps", "150")
    assert proc.returncode == 0, proc.stderr
    s = summary_of(out)
    faulty = load_scenario(config)
    planned = sum(kind == "nan" for i in range(sc.n_uavs) for kind in planned_faults(
        faulty.faults, np.sqrt([sc.delay_variance, sc.doppler_variance]), 0, i, 150).values())
    assert planned >= 5
    assert s["fault_counts"]["nonfinite_input"] == planned
    estimates = [conversions.estimate_from_message(m.message, sc.dt)[0]
                 for m in read_bag(out / "bag", topics=["/target/estimate"])]
    assert len(estimates) == 151 and np.all(np.isfinite(estimates))


BAD_CONFIGS = [
    ("bogus_key: 1", "bogus_key"),
    ("dt: 'one'", "dt"),
    ("dt: 0.0", "dt"),
    ("steps: 0", "steps"),
    ("uav:\n  speed: -1.0", "uav.speed"),
    ("uav:\n  turn_limit: 3.5", "uav.turn_limit"),
    ("uav:\n  turn_limit: 0.0", "uav.turn_limit"),
    ("uav:\n  initial_x: []\n  initial_y: []\n  initial_heading: []", "uav.initial_x"),
    ("filter:\n  gate_probability: 1.5", "filter.gate_probability"),
    ("system:\n  step_timeout: 0.0", "system.step_timeout"),
    ("team:\n  links: star", "team.links"),
    ("team:\n  comm_range: -5.0", "team.comm_range"),
    ("faults:\n  link_loss_probability: 1.5", "faults.link_loss_probability"),
    ("team:\n  architecture: mesh", "team.architecture"),
    ("team:\n  catch_up: maybe", "team.catch_up"),
    ("team:\n  architecture: decentralized\nfaults:\n  link_outage_uav: 3", "faults.link_outage_uav"),
]


def test_bad_configuration_exits_2_naming_the_key(ros_env, tmp_path):
    for n, (text, key) in enumerate(BAD_CONFIGS):
        config = write_config(tmp_path / f"bad{n}.yaml", text)
        proc = run_system(ros_env, tmp_path / f"run{n}", "--config", str(config), timeout=60)
        assert proc.returncode == 2, (text, proc.stderr)
        assert f"'{key}'" in proc.stderr, (text, proc.stderr)
        assert not (tmp_path / f"run{n}").exists()          # before anything started
    proc = run_system(ros_env, tmp_path / "unreadable", "--config", str(tmp_path / "missing.yaml"), timeout=60)
    assert proc.returncode == 2 and "cannot read scenario file" in proc.stderr
    proc = run_system(ros_env, tmp_path / "kill", "--kill", "uav9@10", timeout=60)
    assert proc.returncode == 2 and "--kill" in proc.stderr
    proc = run_system(ros_env, tmp_path / "fleet", "--uavs", "4", "--uav-processes", "2", "--kill", "fleet3@10",
                      timeout=60)
    assert proc.returncode == 2 and "--kill fleet3@10: no process of this run is fleet3" in proc.stderr, proc.stderr
    assert not (tmp_path / "fleet").exists()
    proc = run_system(ros_env, tmp_path / "twice", "--kill", "uav1@10", "--kill", "uav1@20", timeout=60)
    assert proc.returncode == 2 and "already killed by --kill uav1@10" in proc.stderr, proc.stderr


def test_the_kill_variable_names_a_step_or_the_node_exits_2(ros_env):
    from uavtrack_core.scenario import ScenarioError
    from uavtrack_msgs_py.runtime import KILL_AFTER_STEP_VARIABLE, kill_after_step

    assert kill_after_step({}) is None and kill_after_step({KILL_AFTER_STEP_VARIABLE: "12"}) == 12
    with pytest.raises(ScenarioError, match=KILL_AFTER_STEP_VARIABLE):
        kill_after_step({KILL_AFTER_STEP_VARIABLE: "-3"})
    proc = subprocess.run([sys.executable, "-m", "uavtrack_sim.node"], env={**ros_env, KILL_AFTER_STEP_VARIABLE: "x"},
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"{KILL_AFTER_STEP_VARIABLE} must be a step number" in proc.stderr, proc.stderr


def test_a_node_refuses_a_bad_params_file(ros_env, tmp_path):
    config = write_config(tmp_path / "bad.yaml", "uav:\n  turn_limit: 4.0")
    proc = subprocess.run([sys.executable, "-m", "uavtrack_uav.node", "--ros-args", "--params-file", str(config),
                           "-r", "__ns:=/uav1", "-p", "autostart:=true"], env=ros_env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert "uav.turn_limit" in proc.stderr


def test_malformed_bytes_on_a_uav_topic_are_dropped_counted_and_recorded(ros_env, tmp_path):
    """Bytes that are not a message (a raw publisher can send any): the base drops each with reason
    ``malformed`` and the run goes on; the bag keeps them as they came."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    from uavtrack_msgs_py import endpoints, qos

    garbage = [b"\x00\x01\x00\x00\x01", b"\x07\x07not cdr", b"\x00\x01\x00\x00" + b"\xff" * 40]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("garbage", context=context)
    try:
        publisher = endpoints.publisher(node, Vector3Stamped, "/uav1/measurement", qos.CONTROL)
        for data in garbage:          # transient-local: the base and the recorder get them when they match
            publisher.publish(data)
        out = tmp_path / "run"
        # realtime, 6 s of steps: a lockstep run of 30 steps can end before this foreign publisher has matched
        # the base (discovery on a loaded machine); the test waits for the match, with a deadline
        proc = start_run_system(ros_env, out, "--mode", "realtime", "--rate", "5", "--steps", "30")
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() < 2 and proc.poll() is None:   # the base and the recorder
            if time.monotonic() > deadline:
                proc.kill()
                raise AssertionError("the base and the recorder did not match the garbage publisher within 60 s")
            time.sleep(0.05)
        output, _ = proc.communicate(timeout=150)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert proc.returncode == 0, output
    s = summary_of(out)
    assert s["complete"] and s["fault_counts"]["malformed_input"] == len(garbage), s["fault_counts"]
    assert "malformed" in (out / "logs" / "base_station.log").read_text()


def test_a_uav_drops_and_counts_bytes_that_are_not_a_command_or_a_truth(ros_env):
    """The UAV node's side (in this process, so no discovery race: a run of 30 steps can end before a
    foreign publisher has matched every node): garbage on cmd_heading is counted in its flight status,
    which the run's fault log turns into ``malformed_input``; garbage on /target/truth is dropped."""
    import rclpy

    from uavtrack_msgs_py import diagnostics
    from uavtrack_msgs_py.lifecycle import bring_up
    from uavtrack_tools.run.faultlog import FaultLog
    from uavtrack_uav.node import UavNode

    garbage = [b"\x00\x01\x00\x00\x01", b"\x07\x07not cdr", b"\x00\x01\x00\x00" + b"\xff" * 40]
    rclpy.init(args=[])
    try:
        node = UavNode(namespace="/uav2")
        try:
            assert bring_up(node)          # configured and active, as a manager or autostart leaves it
            for data in garbage:
                node.on_command(data)
                node.on_truth(data)
            counts = node.counts(False)
            assert node.malformed_commands == len(garbage) and counts["malformed_commands"] == len(garbage)
            assert node.commands == {} and node.truths == {} and node.agent.step_index == 0
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()
    faultlog = FaultLog(2, 1.0)
    status = diagnostics.status(diagnostics.uav_status_name(1), diagnostics.WARN, "faults handled", {"step": 3, **counts})
    faultlog.on_report(diagnostics.report_from_cdr(diagnostics.diagnostics_cdr(3, 1.0, [status])))
    assert faultlog.counts["malformed_input"] == len(garbage)
    assert {e["node"] for e in faultlog.entries if e["kind"] == "malformed_input"} == {"uav2"}


def test_a_node_waited_for_that_never_subscribes_fails_the_start_naming_it(ros_env, tmp_path):
    """--wait-for-node holds the start until that node has subscribed to every topic; one that never
    does fails the run at the start-up timeout, naming the node and a topic, and leaves no child."""
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--steps", "5", "--startup-timeout", "8", "--wait-for-node", "/no_such_viewer",
                      timeout=90)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "not yet subscribed by the nodes the run waits for: no_such_viewer: /" in proc.stderr, proc.stderr
    summary = summary_of(out)
    assert not summary["complete"] and summary["steps_completed"] == 0 and summary["nodes"]
    for name, child in summary["nodes"].items():
        assert not pid_alive(child["pid"]), name
