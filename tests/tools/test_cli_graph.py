"""``uavtrack topic ...`` and ``uavtrack node list`` against a small running graph."""

from __future__ import annotations

import re

from conftest import publisher_args, run_uavtrack, run_uavtrack_until


def test_topic_echo_prints_every_odometry_field(ros_env, processes):
    processes(publisher_args("--rate", 20), ros_env).wait_for("ready")
    result = run_uavtrack(["topic", "echo", "/odom", "--once", "--timeout", "60"], ros_env)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    for fragment in ("header:\n  stamp:\n    sec: ", "    nanosec: 0\n  frame_id: map\n", "child_frame_id: uav",
                     "pose:\n  pose:\n    position:\n      x: ", "    orientation:\n", "      w: 1.0\n",
                     "  covariance:\n  - 0.5\n", "twist:\n  twist:\n    linear:\n", "    angular:\n"):
        assert fragment in text, text
    assert text.rstrip().endswith("---") and text.count("---") == 1
    assert text.count("\n  - ") == 72  # two 36-element covariances

    field = run_uavtrack(["topic", "echo", "odom", "--once", "--timeout", "60", "--field", "header.frame_id"], ros_env)
    assert field.returncode == 0 and field.stdout == "map\n---\n", field


def test_topic_hz_reports_twenty_hertz(ros_env, processes):
    processes(publisher_args("--rate", 20), ros_env).wait_for("ready")
    result = run_uavtrack(["topic", "hz", "/odom", "--duration", "4"], ros_env)
    assert result.returncode == 0, result.stderr
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", result.stdout)]
    assert rates and abs(rates[-1] - 20.0) <= 1.0, result.stdout
    assert re.search(r"\tmin: [0-9.]+s max: [0-9.]+s std dev: [0-9.]+s window: \d+", result.stdout)


def test_node_list_topic_list_and_topic_info(ros_env, processes):
    processes(publisher_args("--rate", 5, "--name", "tracker", "--namespace", "/uav1"), ros_env).wait_for("ready")
    processes(publisher_args("--latched", 2, "--name", "base"), ros_env).wait_for("ready")

    expected_nodes = ["/base", "/uav1/tracker"]
    nodes = run_uavtrack_until(["node", "list"], ros_env, lambda r: r.stdout.split() == expected_nodes)
    assert nodes.returncode == 0 and nodes.stdout.split() == expected_nodes, nodes

    wanted = {"/uav1/odom [nav_msgs/msg/Odometry]", "/latched [std_msgs/msg/String]"}
    topics = run_uavtrack_until(["topic", "list", "-t"], ros_env, lambda r: wanted <= set(r.stdout.splitlines()))
    assert wanted <= set(topics.stdout.splitlines()), topics

    expected_info = ["Type: std_msgs/msg/String", "Publisher count: 1", "Subscription count: 0"]
    info = run_uavtrack_until(["topic", "info", "/latched"], ros_env,
                              lambda r: r.stdout.splitlines() == expected_info)
    assert info.returncode == 0 and info.stdout.splitlines() == expected_info, info

    verbose = run_uavtrack_until(["topic", "info", "/latched", "-v"], ros_env,
                                 lambda r: "Node name: base" in r.stdout).stdout
    for line in ("Node name: base", "Node namespace: /", "Endpoint type: PUBLISHER", "QoS profile:",
                 "  Reliability: RELIABLE", "  Durability: TRANSIENT_LOCAL", "  Lifespan: Infinite",
                 "  Deadline: Infinite", "  Liveliness: AUTOMATIC"):
        assert line in verbose.splitlines(), verbose
    assert re.search(r"^GID: [0-9a-f.]+$", verbose, re.M) and "History (Depth):" in verbose


def test_missing_topic_fails_with_exit_status_1(ros_env):
    echo = run_uavtrack(["topic", "echo", "/nowhere", "--timeout", "0.5"], ros_env)
    assert echo.returncode == 1 and "topic '/nowhere' not found" in echo.stderr
    info = run_uavtrack(["topic", "info", "/nowhere", "--spin-time", "0.5"], ros_env)
    assert info.returncode == 1 and "/nowhere" in info.stderr
