"""Managed nodes through ``uavtrack lifecycle``, as a user drives them with ``ros2 lifecycle``: every
transition of the sim, a UAV and the base station started by hand (no manager), a bad parameter
refused at configure, and the errors of an unknown node or transition."""

from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import run_uavtrack, run_uavtrack_until

#: long enough for a fresh participant to find the node on a loaded machine (returns as soon as it does)
WAIT_ARGS = ["--timeout", "30"]
NODES = {"/sim": "uavtrack_sim.node", "/uav1/uav": "uavtrack_uav.node", "/base_station": "uavtrack_base.node"}


def start_node(processes, env, module: str, *ros_args: str):
    args = [sys.executable, "-m", module, "--ros-args", "-p", "use_sim_time:=true", *ros_args]
    if module == "uavtrack_uav.node":
        args += ["-r", "__ns:=/uav1"]
    return processes(args, env)


def state_of(env, node: str) -> str:
    result = run_uavtrack(["lifecycle", "get", node, *WAIT_ARGS], env)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def set_transition(env, node: str, transition: str) -> None:
    result = run_uavtrack(["lifecycle", "set", node, transition, *WAIT_ARGS], env)
    assert result.returncode == 0 and result.stdout.strip() == "Transitioning successful", (result.stdout,
                                                                                            result.stderr)


def every_transition_of(env, name: str) -> None:
    """One node through ``uavtrack lifecycle``: its offered and all transitions listed, then configure,
    activate, deactivate, cleanup, configure, activate, each checked with ``get``."""
    assert state_of(env, name) == "unconfigured [1]"
    offered = run_uavtrack(["lifecycle", "list", name, *WAIT_ARGS], env).stdout
    assert "- configure [1]\n\tStart: unconfigured\n\tGoal: configuring" in offered, offered
    assert "- shutdown [5]" in offered
    graph = run_uavtrack(["lifecycle", "list", name, "--all", *WAIT_ARGS], env).stdout
    assert "- activate [3]" in graph and "- deactivate [4]" in graph
    for transition, state in (("configure", "inactive [2]"), ("activate", "active [3]"),
                              ("deactivate", "inactive [2]"), ("cleanup", "unconfigured [1]"),
                              ("configure", "inactive [2]"), ("activate", "active [3]")):
        set_transition(env, name, transition)
        assert state_of(env, name) == state, (name, transition)


def test_every_transition_of_each_node_through_the_command_line(ros_env, processes):
    started = {name: start_node(processes, ros_env, module) for name, module in NODES.items()}
    listed = run_uavtrack_until(["lifecycle", "nodes"], ros_env,
                                lambda r: set(NODES) <= set(r.stdout.split()))
    assert set(NODES) <= set(listed.stdout.split()), listed.stdout
    count = run_uavtrack_until(["lifecycle", "nodes", "-c"], ros_env, lambda r: r.stdout.strip() == "3")
    assert count.stdout.strip() == "3"
    every = run_uavtrack(["lifecycle", "get", *WAIT_ARGS], ros_env)
    assert every.returncode == 0 and all(f"{name}: unconfigured [1]" in every.stdout for name in NODES), every.stdout
    # the three nodes' sequences are independent: each in a thread of its own (the assertions come back
    # through the futures' results)
    with ThreadPoolExecutor(len(NODES)) as pool:
        for future in [pool.submit(every_transition_of, ros_env, name) for name in NODES]:
            future.result()
    info = run_uavtrack(["node", "info", "/base_station", "--spin-time", "10"], ros_env).stdout
    assert "/base_station/change_state: lifecycle_msgs/srv/ChangeState" in info, info
    assert "/base_station/get_state: lifecycle_msgs/srv/GetState" in info
    for name, process in started.items():
        set_transition(ros_env, name, "shutdown")      # from active: the process finishes and exits 0
        assert process.popen.wait(timeout=30) == 0, process.output


def test_a_bad_parameter_fails_configure_with_the_reason_and_the_node_stays_unconfigured(ros_env, processes,
                                                                                          tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    uav:\n      turn_limit: 4.0\n")
    uav = start_node(processes, ros_env, "uavtrack_uav.node", "--params-file", str(bad))
    run_uavtrack_until(["lifecycle", "nodes"], ros_env, lambda r: "/uav1/uav" in r.stdout.split())
    refused = run_uavtrack(["lifecycle", "set", "/uav1/uav", "configure", *WAIT_ARGS], ros_env)
    assert refused.returncode == 1 and "Transitioning failed" in refused.stderr, (refused.stdout, refused.stderr)
    assert state_of(ros_env, "/uav1/uav") == "unconfigured [1]"
    uav.wait_for("configure failed: parameter 'uav.turn_limit'")
    assert uav.popen.poll() is None                   # it waits, unconfigured, for better parameters


def test_an_unknown_node_or_transition_is_a_clear_error(ros_env, processes):
    start_node(processes, ros_env, "uavtrack_sim.node")
    run_uavtrack_until(["lifecycle", "nodes"], ros_env, lambda r: "/sim" in r.stdout.split())
    missing = run_uavtrack(["lifecycle", "get", "/nobody", "--timeout", "2"], ros_env)
    assert missing.returncode == 1 and "Node not found: '/nobody'" in missing.stderr, missing.stderr
    wrong = run_uavtrack(["lifecycle", "set", "/sim", "activate", *WAIT_ARGS], ros_env)
    assert wrong.returncode == 1, wrong.stdout
    assert "Unknown transition requested, available ones are:\n- configure [1]\n- shutdown [5]" in wrong.stderr


@pytest.mark.parametrize("module", ["uavtrack_sim.node", "uavtrack_uav.node"])
def test_autostart_brings_a_node_alone_up_and_a_bad_parameter_exits_2(ros_env, processes, module, tmp_path):
    name = "/sim" if module == "uavtrack_sim.node" else "/uav1/uav"
    start_node(processes, ros_env, module, "-p", "autostart:=true")
    run_uavtrack_until(["lifecycle", "nodes"], ros_env, lambda r: name in r.stdout.split())
    assert state_of(ros_env, name) == "active [3]"
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    dt: -1.0\n")
    refused = start_node(processes, ros_env, module, "-p", "autostart:=true", "--params-file", str(bad))
    assert refused.popen.wait(timeout=60) == 2, refused.output
    assert "'dt'" in refused.output
