"""The decentralized team as a graph: the sim and one member node per UAV, no base station; lockstep
equals the offline ``simulate_team`` of the same seed bit for bit, and a killed UAV stops nobody."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor

from uavtrack_core.decentralized.simulation import simulate_team
from uavtrack_core.scenario import formation_parameters, load_scenario, with_formation, write_params_file
from uavtrack_msgs_py import conversions, qos, topics
from uavtrack_msgs_py.runtime import KILL_AFTER_STEP_VARIABLE
from uavtrack_tools.run.layout import graph_processes

STEPS = 25


def run_team(ros_env, tmp_path, scenario, killed: dict | None = None):
    """Run the sim and N members (``killed``: UAV index -> the step after which it SIGKILLs itself) to
    their end; (exit codes sim first, estimates {(step, uav): (state, P, step)}, logs)."""
    n = scenario.n_uavs
    params = write_params_file(scenario, tmp_path / "team.yaml")
    logs = {name: tmp_path / f"{name}.log" for name in ["sim"] + [f"uav{i + 1}" for i in range(n)]}
    killed = killed or {}

    def start(module, log, arguments=(), env=ros_env):
        return subprocess.Popen([sys.executable, "-m", module, "--ros-args", "--params-file", str(params), *arguments,
                                 "-p", "autostart:=true"], env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)

    # the processes of the layout run_system and the launch files share
    children = [start(p.module, logs[p.name], p.ros_arguments(params)[2:],
                      {**ros_env, KILL_AFTER_STEP_VARIABLE: str(killed[p.uavs[0]])} if p.uavs and p.uavs[0] in killed
                      else ros_env) for p in graph_processes(n, 1, decentralized=True)]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("team_reader", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    estimates: dict[tuple[int, int], tuple] = {}

    def take(i, msg):
        state, covariance, k = conversions.estimate_from_message(msg, scenario.dt)
        estimates[(k, i)] = (state, covariance, k)

    try:
        for i in range(n):
            node.create_subscription(Odometry, topics.uav_topic(i, topics.UAV_ESTIMATE),
                                     lambda m, i=i: take(i, m), qos.CONTROL)
        deadline = time.monotonic() + 300.0
        while any(c.poll() is None for c in children):
            assert time.monotonic() < deadline, {name: p.read_text()[-2000:] for name, p in logs.items()}
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        for c in children:
            if c.poll() is None:
                c.kill()
            c.wait(10)
    return [c.returncode for c in children], estimates, logs


@pytest.mark.parametrize("keys", [{"team.links": "ring", "faults.link_loss_probability": 0.2},
                                  {"team.links": "range", "team.comm_range": 500.0, "controller": "mem"},
                                  {"team.links": "ring", "faults.link_loss_probability": 0.3, "team.relay_rounds": 2},
                                  {"faults.link_outage_uav": 3, "faults.link_outage_start": 8,
                                   "faults.link_outage_steps": 6, "faults.link_loss_probability": 0.1}],
                         ids=["lossy-ring-osa", "range-mem", "lossy-ring-two-relay-rounds", "outage-catch-up"])
def test_a_team_of_four_in_lockstep_equals_the_offline_team(ros_env, tmp_path, keys):
    scenario = load_scenario(**{"team.architecture": "decentralized", "steps": STEPS}).with_parameters(
        **formation_parameters(4), **keys)
    offline = simulate_team(scenario)
    # what the run exercises: links that drop, records fused late by re-filtering
    assert sum(c.late for c in offline.counts) > 0 and offline.heard[1:].sum(axis=2).min() < 3
    codes, estimates, logs = run_team(ros_env, tmp_path, scenario)
    assert codes == [0] * 5, {n: p.read_text()[-2000:] for n, p in logs.items()}
    assert sorted(estimates) == [(k, i) for k in range(STEPS + 1) for i in range(4)]
    for (k, i), (state, covariance, _) in estimates.items():
        assert np.array_equal(state, offline.estimates[k, i]), (k, i, state - offline.estimates[k, i])
        assert np.array_equal(covariance[:2, :2], offline.covariances[k, i, :2, :2]), (k, i)
    assert "records fused" in logs["uav1"].read_text()


def test_a_uav_killed_mid_run_leaves_the_others_tracking(ros_env, tmp_path):
    steps, kill_after = 40, 15
    scenario = with_formation(load_scenario(**{"team.architecture": "decentralized", "steps": steps,
                                               "system.step_timeout": 2.0}), 3)
    offline = simulate_team(scenario)
    codes, estimates, logs = run_team(ros_env, tmp_path, scenario, killed={1: kill_after})
    assert codes[0] == 0 and codes[1] == 0 and codes[3] == 0, {n: p.read_text()[-2000:] for n, p in logs.items()}
    assert codes[2] == -9                                  # UAV 2 SIGKILLed itself before step 16
    assert {k for k, i in estimates if i == 1} == set(range(kill_after + 1))
    for i in (0, 2):
        assert {k for k, j in estimates if j == i} == set(range(steps + 1))
        for k in range(kill_after + 1):                    # the same run up to the fault
            assert np.array_equal(estimates[(k, i)][0], offline.estimates[k, i])
    errors = {i: np.hypot(*(offline.truth[1:, :2] - np.array([estimates[(k, i)][0][:2]
                                                              for k in range(1, steps + 1)])).T) for i in (0, 2)}
    worst = max(np.sqrt(np.mean(e ** 2)) for e in errors.values())
    fault_free = np.sqrt(np.mean(offline.position_errors()[1:] ** 2, axis=0)).max()
    assert worst < 2.0 * fault_free, (worst, fault_free)
    assert "nothing from UAV(s) 2" in logs["uav1"].read_text()
    assert "no estimate from UAV(s) 2" in logs["sim"].read_text()


def test_peer_messages_cross_bit_for_bit_and_refuse_other_bytes():
    from uavtrack_core.decentralized.fusion import Record
    from uavtrack_core.decentralized.planning import Intent
    from uavtrack_msgs_py import clouds, peers
    from uavtrack_msgs_py.cdr import CdrError

    records = [Record(2, 7, 1234.5678901234, -3.000000000000001, 250.1, -0.3, 2.9), Record(0, 6, 1.0, 2.0, 3.0, 4.0, -1.5)]
    data = peers.records_cdr(2, records, 7, 1.0)
    assert peers.records_from_cdr(data, 1.0) == (records, 7)
    message = clouds.cloud_message(data)              # rclpy reads it as a PointCloud2
    assert message.width == 2 and message.header.frame_id == "uav3/base_link"
    assert peers.records_from_cdr(peers.records_cdr(0, [], 3, 1.0), 1.0) == ([], 3)
    intent = Intent(1, 9, 2, 10.0, -20.0, 0.1234567890123)
    assert peers.intent_from_cdr(peers.intent_cdr(intent, 1.0)) == intent
    with pytest.raises(CdrError):
        peers.intent_from_cdr(data)                   # a packet is not an intent
    with pytest.raises(CdrError):
        peers.records_from_cdr(peers.intent_cdr(intent, 1.0), 1.0)


def test_the_launch_graph_of_a_decentralized_scenario_is_the_sim_and_the_members(tmp_path):
    from uavtrack_bringup.launch_graph import ARGUMENTS, launch_graph

    params = write_params_file(with_formation(load_scenario(**{"team.architecture": "decentralized"}), 3),
                               tmp_path / "team.yaml")
    values = {name: default for name, default, _ in ARGUMENTS} | {"params_file": str(params)}
    graph = launch_graph(values, tmp_path / "out")
    assert [(p.name, p.module) for p in graph.processes] == [("sim", "uavtrack_sim.node")] + [
        (f"uav{i}", "uavtrack_uav.member") for i in (1, 2, 3)]
    assert graph.managed_nodes == ["/sim", "/uav1/uav", "/uav2/uav", "/uav3/uav"]
