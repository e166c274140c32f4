"""The fleet layout: UAV nodes hosted several to a process, each still its own node."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from uavtrack_msgs_py import topics

from .helpers import ROOT, bag_estimates, offline_estimates, run_system, summary

STEPS = 60


def uav_topics(n: int) -> set[str]:
    return {topics.uav_topic(i, rel) for i in range(n)
            for rel in (topics.UAV_ODOM, topics.UAV_MEASUREMENT, topics.UAV_CMD_HEADING)}


def test_six_uavs_in_two_fleet_processes_equal_offline(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--uavs", "6", "--uav-processes", "2", "--steps", str(STEPS))
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == STEPS
    assert s["uav_processes"] == {"fleet1": ["uav1", "uav2", "uav3"], "fleet2": ["uav4", "uav5", "uav6"]}
    assert set(s["nodes"]) == {"sim", "fleet1", "fleet2", "base_station"}
    estimates = bag_estimates(out)
    ros = np.array([estimates[k] for k in range(STEPS + 1)])
    assert np.max(np.abs(ros - offline_estimates(out))) == 0.0
    counts = s["bag_message_counts"]
    for i in range(6):
        assert counts[topics.uav_topic(i, topics.UAV_ODOM)] == STEPS + 1
        assert counts[topics.uav_topic(i, topics.UAV_MEASUREMENT)] == STEPS
        assert counts[topics.uav_topic(i, topics.UAV_CMD_HEADING)] == STEPS
    log = (out / "logs" / "fleet2.log").read_text()
    assert "hosting UAVs [4, 5, 6] in one process" in log
    for uav_id in (4, 5, 6):   # each its own node, with its own logger name
        assert f"[uav{uav_id}.uav]: UAV {uav_id} finished: {STEPS} steps" in log


def test_a_killed_fleet_process_takes_its_uavs_and_the_run_goes_on(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--uavs", "6", "--uav-processes", "2", "--steps", "200",
                        "--kill", "fleet2@50")
    assert result.returncode == 0, result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 200
    died = [f for f in s["faults"] if f["kind"] == "node_died"]
    assert sorted(f["node"] for f in died) == ["uav4", "uav5", "uav6"]
    assert all(f["process"] == "fleet2" and f["exit_code"] == -9 for f in died)
    for uav_id in (1, 2, 3):
        assert s["uav_last_used_step"][f"uav{uav_id}"] == 200
    for uav_id in (4, 5, 6):
        assert 50 <= s["uav_last_used_step"][f"uav{uav_id}"] < 200
        assert f"uav{uav_id}" in s["stale_uavs"]
    assert "fleet2" in result.stderr and "uav4, uav5, uav6" in result.stderr


def test_a_respawned_fleet_process_brings_its_uavs_back(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--uavs", "4", "--uav-processes", "2", "--steps", "200",
                        "--kill", "uav3@50", "--respawn")
    assert result.returncode == 0, result.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["fleet2"]["restarts"] == 1 and s["nodes"]["fleet2"]["exit_code"] == 0
    died = [f for f in s["faults"] if f["kind"] == "node_died"]
    assert sorted(f["node"] for f in died) == ["uav3", "uav4"] and all("respawned" in f["action"] for f in died)
    for uav_id in (1, 2, 3, 4):   # the respawned UAVs' measurements are used again, to the last step
        assert s["uav_last_used_step"][f"uav{uav_id}"] == 200
    resume = (out / "respawn" / "fleet2_1.yaml").read_text()
    assert "/uav3/uav:" in resume and "/uav4/uav:" in resume
    log = (out / "logs" / "fleet2.log").read_text()
    assert "[uav3.uav]: UAV 3 of 4" in log and "resuming after step" in log


def test_a_fleet_process_started_by_hand_refuses_bad_uav_ids(ros_env, tmp_path):
    for ids, words in (("[]", "uav_ids"), ("[1,1]", "distinct"), ("[3]", "uav_id")):
        proc = subprocess.run([sys.executable, "-m", "uavtrack_uav.fleet", "--ros-args", "-p", f"uav_ids:={ids}",
                               "-p", "autostart:=true"],
                              env=ros_env, cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, (ids, proc.stdout, proc.stderr)
        assert words in proc.stderr, (ids, proc.stderr)


def test_a_layout_that_does_not_fit_the_team_is_refused(ros_env, tmp_path):
    for k in ("0", "3"):
        result = run_system(ros_env, tmp_path / f"k{k}", "--uav-processes", k)
        assert result.returncode == 2, result.stderr
        assert "--uav-processes must be in [1, N = 2]" in result.stderr
        assert not (tmp_path / f"k{k}").exists()     # refused before anything started


def test_uav_groups_cover_the_team_in_near_equal_blocks():
    from uavtrack_tools.ros.layout import default_uav_processes, uav_groups

    for n in range(1, 70):
        for k in {1, 2, 3, n}:
            if k > n:
                continue
            groups = uav_groups(n, k)
            assert [i for g in groups for i in g] == list(range(n))
            assert max(map(len, groups)) - min(map(len, groups)) <= 1
    assert [default_uav_processes(n, cores=2) for n in (1, 2, 4, 5, 32, 33, 64)] == [1, 2, 4, 2, 2, 2, 2]
    assert [default_uav_processes(n, cores=1) for n in (1, 4, 5, 32, 33, 64, 65)] == [1, 4, 1, 1, 2, 2, 3]
    assert [default_uav_processes(n, cores=16) for n in (4, 5, 8, 64)] == [4, 5, 8, 16]


def test_a_fleet_has_one_clock_subscription_and_every_uav_node_follows_it(ros_env):
    """Sim time: the container's /clock subscription drives every hosted node's clock (not one each)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    from uavtrack_msgs_py import conversions, qos
    from uavtrack_uav.fleet import fleet_nodes

    rclpy.init(args=["x", "--ros-args", "-p", "use_sim_time:=true", "-p", "uav_ids:=[1,2]"])
    nodes = []
    try:
        nodes = list(fleet_nodes())
        container, uavs = nodes[0], nodes[1:]
        clock_subscriptions = {node.get_fully_qualified_name(): [s.topic_name for s in node.subscriptions]
                               .count(topics.CLOCK) for node in nodes}
        assert clock_subscriptions == {"/uav_fleet": 1, "/uav1/uav": 0, "/uav2/uav": 0}
        # no rclpy default QoS event handlers on the UAV nodes' endpoints (uavtrack_msgs_py.endpoints)
        assert all(not s.event_handlers for uav in uavs for s in uav.subscriptions)
        assert all(not p.event_handlers for uav in uavs for p in uav.publishers if p.topic_name != "/parameter_events")
        ticker = Node("ticker")
        nodes.append(ticker)
        pub = ticker.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        pub.publish(conversions.clock_message(7, 1.0))
        deadline = time.monotonic() + 10.0
        while container.get_clock().now().nanoseconds != 7_000_000_000 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert [uav.get_clock().now().nanoseconds for uav in uavs] == [7_000_000_000] * 2
        executor.shutdown()
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()

