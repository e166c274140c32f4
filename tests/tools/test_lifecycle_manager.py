"""The ``lifecycle_manager`` node brings a graph that someone else started (as the bringup's launch file
starts it: the processes of ``launch_graph``, each with the name and namespace launch_ros gives it) to
active, with the estimate flowing; ``~/is_active`` and ``~/shutdown`` answer as Nav2's manager's do; a bad
parameter is refused."""

from __future__ import annotations

import sys
import time

import pytest

from conftest import run_uavtrack, run_uavtrack_until
from uavtrack_bringup.launch_graph import ARGUMENTS, launch_graph

DEFAULTS = {name: default for name, default, _text in ARGUMENTS}
WAIT_ARGS = ["--timeout", "30"]


def launch_command(process, params_file) -> list[str]:
    """What launch_ros runs for a process of the graph: its executable's module with its ROS arguments,
    and for a (Lifecycle)Node with a name the ``__node`` and ``__ns`` remaps launch_ros adds."""
    argv = [sys.executable, "-m", process.module, "--ros-args", *process.ros_arguments(params_file)]
    if process.node_name is not None:
        argv += ["-r", f"__node:={process.node_name}", "-r", f"__ns:={process.namespace or '/'}"]
    return argv


def manager_command(nodes: list[str], *parameters: str) -> list[str]:
    """The manager as the launch file starts it (without the graph's params file: the paper's scenario)."""
    return [sys.executable, "-m", "uavtrack_tools.run.lifecycle_node", "--ros-args",
            "-p", f"node_names:=[{','.join(nodes)}]", *parameters]


def trigger(service: str, deadline_s: float = 60.0):
    """Call a std_srvs/Trigger service from this process (its domain is the test's); the response."""
    import rclpy
    from std_srvs.srv import Trigger

    rclpy.init()
    try:
        node = rclpy.create_node("trigger_caller")
        client = node.create_client(Trigger, service)
        deadline = time.monotonic() + deadline_s
        while not client.wait_for_service(timeout_sec=0.5):
            assert time.monotonic() < deadline, f"{service} not seen within {deadline_s} s"
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=max(deadline - time.monotonic(), 1.0))
        assert future.done(), f"{service} did not answer within {deadline_s} s"
        return future.result()
    finally:
        rclpy.try_shutdown()


def test_the_manager_brings_a_launched_graph_to_active_and_shuts_it_down(ros_env, processes, tmp_path):
    graph = launch_graph(dict(DEFAULTS, mode="realtime", rate="4", steps="400"), tmp_path)
    for process in graph.processes:
        processes(launch_command(process, graph.params_file), ros_env)
    manager = processes(manager_command(graph.managed_nodes, "--params-file", str(graph.params_file),
                                        "-p", "shutdown_at_end:=false"), ros_env)
    manager.wait_for("every node active in", timeout=90)
    every = run_uavtrack(["lifecycle", "get", *WAIT_ARGS], ros_env)
    assert all(f"{name}: active [3]" in every.stdout for name in graph.managed_nodes), every.stdout
    echoed = run_uavtrack(["topic", "echo", "/target/estimate", "--once", "--timeout", "30"], ros_env)
    assert echoed.returncode == 0 and "pose:" in echoed.stdout, echoed.stdout + echoed.stderr
    assert trigger("/lifecycle_manager/is_active").success
    down = trigger("/lifecycle_manager/shutdown")
    assert down.success, down.message
    finalized = run_uavtrack_until(["lifecycle", "get", *WAIT_ARGS], ros_env,
                                   lambda r: "active [3]" not in r.stdout, deadline_s=30)
    assert "active [3]" not in finalized.stdout, finalized.stdout
    assert not trigger("/lifecycle_manager/is_active").success


def test_a_node_that_never_appears_fails_the_bring_up_by_name(ros_env, processes):
    manager = processes(manager_command(["/sim", "/base_station"], "-p", "startup_timeout:=3.0"), ros_env)
    manager.wait_for("bring-up failed: not up within 3 s (lifecycle services not seen: /sim, /base_station)",
                     timeout=60)
    assert manager.popen.poll() is None         # it stays up, its services answering, as Nav2's does


@pytest.mark.parametrize(("parameters", "message"), [
    ((), "parameter 'node_names' is empty"),
    (("-p", "node_names:=[/sim,/nobody]"), "parameter 'node_names': /nobody is not a managed node of the uavtrack"),
    (("-p", "node_names:=[/sim]", "-p", "startup_timeout:=-1.0"), "parameter 'startup_timeout' must be positive"),
])
def test_a_bad_parameter_exits_2_naming_it(ros_env, processes, parameters, message):
    manager = processes([sys.executable, "-m", "uavtrack_tools.run.lifecycle_node", "--ros-args", *parameters],
                        ros_env)
    manager.wait_for(message, timeout=60)
    assert manager.popen.wait(timeout=30) == 2


def test_at_the_end_of_the_run_the_manager_shuts_every_node_down(ros_env, processes, tmp_path):
    """Lockstep, 30 steps: once the estimate of step 30 is seen, the nodes are shut down the way run_system
    shuts them down, so they exit without waiting out their own time-out for a manager."""
    graph = launch_graph(dict(DEFAULTS, steps="30"), tmp_path)
    started = [processes(launch_command(process, graph.params_file), ros_env) for process in graph.processes]
    manager = processes(manager_command(graph.managed_nodes, "--params-file", str(graph.params_file)), ros_env)
    manager.wait_for("step 30 closed: the run is over", timeout=120)
    manager.wait_for("every node shut down", timeout=60)
    for process in started:
        assert process.popen.wait(timeout=60) == 0, process.output
        assert "no lifecycle shutdown within" not in process.output, process.output
