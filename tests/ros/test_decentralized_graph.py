"""The decentralized team as a graph: the sim and one member node per UAV, no base station; lockstep
equals the offline ``simulate_team`` of the same seed bit for bit."""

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
from uavtrack_core.scenario import load_scenario, with_formation, write_params_file
from uavtrack_msgs_py import conversions, qos, topics

STEPS = 25


def start(ros_env, module: str, params, log, *arguments) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", module, "--ros-args", "--params-file", str(params), *arguments,
                             "-p", "autostart:=true"], env=ros_env, stdout=log.open("w"), stderr=subprocess.STDOUT)


@pytest.mark.parametrize("keys", [{"team.links": "ring", "faults.link_loss_probability": 0.2},
                                  {"team.links": "range", "team.comm_range": 500.0, "controller": "mem"}],
                         ids=["lossy-ring-osa", "range-mem"])
def test_a_team_of_four_in_lockstep_equals_the_offline_team(ros_env, tmp_path, keys):
    scenario = with_formation(load_scenario(**{"team.architecture": "decentralized", "steps": STEPS, **keys}), 4)
    offline = simulate_team(scenario)
    # what the run exercises: links that drop, records fused late by re-filtering
    assert sum(c.late for c in offline.counts) > 0 and offline.heard[1:].sum(axis=2).min() < 3
    params = write_params_file(scenario, tmp_path / "team.yaml")
    logs = {name: tmp_path / f"{name}.log" for name in ["sim"] + [f"uav{i + 1}" for i in range(4)]}
    children = [start(ros_env, "uavtrack_sim.node", params, logs["sim"])]
    children += [start(ros_env, "uavtrack_uav.member", params, logs[f"uav{i + 1}"], "-r", f"__ns:=/uav{i + 1}")
                 for i in range(4)]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("team_reader", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    estimates: dict[tuple[int, int], tuple] = {}
    try:
        for i in range(4):
            node.create_subscription(
                Odometry, topics.uav_topic(i, topics.UAV_ESTIMATE),
                lambda m, i=i: estimates.__setitem__((conversions.estimate_from_message(m, scenario.dt)[2], i),
                                                     conversions.estimate_from_message(m, scenario.dt)), qos.CONTROL)
        deadline = time.monotonic() + 300.0
        while any(c.poll() is None for c in children):
            assert time.monotonic() < deadline, {n: p.read_text()[-2000:] for n, p in logs.items()}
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
    assert [c.returncode for c in children] == [0] * 5, {n: p.read_text()[-2000:] for n, p in logs.items()}
    assert sorted(estimates) == [(k, i) for k in range(STEPS + 1) for i in range(4)]
    for (k, i), (state, covariance, _) in estimates.items():
        assert np.array_equal(state, offline.estimates[k, i]), (k, i, state - offline.estimates[k, i])
        assert np.array_equal(covariance[:2, :2], offline.covariances[k, i, :2, :2]), (k, i)
    assert "records fused" in logs["uav1"].read_text()
