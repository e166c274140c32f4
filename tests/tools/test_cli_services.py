"""``uavtrack service ...``, ``topic type|find`` and ``param load`` against the graph's own nodes: the sim and
the base station started by hand with ``autostart`` (active, idle: no UAVs, so the run never starts)."""

from __future__ import annotations

import sys

import pytest

from conftest import run_uavtrack, run_uavtrack_until

#: the services every managed node of the graph offers: its lifecycle and parameter services and rclpy's
#: type description service
NODE_SERVICES = {
    "change_state": "lifecycle_msgs/srv/ChangeState",
    "describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "get_available_states": "lifecycle_msgs/srv/GetAvailableStates",
    "get_available_transitions": "lifecycle_msgs/srv/GetAvailableTransitions",
    "get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "get_parameters": "rcl_interfaces/srv/GetParameters",
    "get_state": "lifecycle_msgs/srv/GetState",
    "get_transition_graph": "lifecycle_msgs/srv/GetAvailableTransitions",
    "get_type_description": "type_description_interfaces/srv/GetTypeDescription",
    "list_parameters": "rcl_interfaces/srv/ListParameters",
    "set_parameters": "rcl_interfaces/srv/SetParameters",
    "set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically",
}
NODES = ("/base_station", "/sim")
WAITING = "waiting for service to become available...\n"


def text(lines) -> str:
    return "".join(f"{line}\n" for line in lines)


@pytest.fixture
def graph(ros_env, processes):
    """The sim and the base station, each bringing itself to active."""
    for module in ("uavtrack_sim.node", "uavtrack_base.node"):
        processes([sys.executable, "-m", module, "--ros-args", "-p", "use_sim_time:=true", "-p", "autostart:=true"],
                  ros_env)
    listed = run_uavtrack_until(["lifecycle", "get"], ros_env,
                                lambda r: all(f"{node}: active [3]" in r.stdout for node in NODES))
    assert all(f"{node}: active [3]" in listed.stdout for node in NODES), listed
    return ros_env


def test_service_list_type_and_find(graph):
    names = [f"{node}/{service}" for node in NODES for service in NODE_SERVICES]
    listing = run_uavtrack_until(["service", "list"], graph, lambda r: r.stdout == text(names))
    assert listing.returncode == 0 and listing.stdout == text(names), listing
    typed = [f"{node}/{service} [{kind}]" for node in NODES for service, kind in NODE_SERVICES.items()]
    with_types = run_uavtrack_until(["service", "list", "-t"], graph, lambda r: r.stdout == text(typed))
    assert with_types.stdout == text(typed), with_types
    count = run_uavtrack_until(["service", "list", "-c"], graph, lambda r: r.stdout == "24\n")
    assert count.stdout == "24\n", count

    kind = run_uavtrack(["service", "type", "/base_station/get_state"], graph)
    assert kind.returncode == 0 and kind.stdout == "lifecycle_msgs/srv/GetState\n", kind
    absent = run_uavtrack(["service", "type", "/base_station/no_such_service", "--spin-time", "1"], graph)
    assert (absent.returncode, absent.stdout, absent.stderr) == (1, "", ""), absent   # as ros2: nothing, exit 1

    found = run_uavtrack_until(["service", "find", "lifecycle_msgs/srv/GetState"], graph,
                               lambda r: r.stdout == "/base_station/get_state\n/sim/get_state\n")
    assert found.stdout == "/base_station/get_state\n/sim/get_state\n", found
    transitions = run_uavtrack_until(["service", "find", "lifecycle_msgs/srv/GetAvailableTransitions", "-c"], graph,
                                     lambda r: r.stdout == "4\n")
    assert transitions.stdout == "4\n", transitions


def test_service_call_prints_request_and_response_as_ros2(graph, processes):
    state = run_uavtrack(["service", "call", "/base_station/get_state", "lifecycle_msgs/srv/GetState"], graph)
    answer = ("requester: making request: lifecycle_msgs.srv.GetState_Request()\n\n"
              "response:\nlifecycle_msgs.srv.GetState_Response(current_state=lifecycle_msgs.msg.State(id=3, "
              "label='active'))\n\n")
    assert state.returncode == 0 and state.stdout in (answer, WAITING + answer), state

    values = run_uavtrack(["service", "call", "/sim/get_parameters", "rcl_interfaces/srv/GetParameters",
                           "{names: [controller, dt]}"], graph)
    answer = ("requester: making request: rcl_interfaces.srv.GetParameters_Request(names=['controller', 'dt'])\n\n"
              "response:\nrcl_interfaces.srv.GetParameters_Response(values=["
              + ", ".join(f"rcl_interfaces.msg.ParameterValue(type={kind}, bool_value=False, integer_value=0, "
                          f"double_value={double}, string_value={string!r}, byte_array_value=[], bool_array_value=[], "
                          "integer_array_value=[], double_array_value=[], string_array_value=[])"
                          for kind, double, string in ((4, 0.0, "osa"), (3, 1.0, "")))
              + "])\n\n")
    assert values.returncode == 0 and values.stdout in (answer, WAITING + answer), values

    repeated = processes([sys.executable, "-m", "uavtrack_tools.cli", "service", "call", "/sim/get_state",
                          "lifecycle_msgs/srv/GetState", "-r", "20"], graph)
    repeated.wait_for(lambda line: repeated.lines.count("response:") >= 3, timeout=60)
    assert repeated.interrupt() == 0
    assert repeated.lines.count("requester: making request: lifecycle_msgs.srv.GetState_Request()") >= 3


def test_service_call_refuses_what_ros2_refuses(graph):
    unknown = run_uavtrack(["service", "call", "/base_station/get_state", "lifecycle_msgs/srv/NoSuchService"], graph)
    assert unknown.returncode == 1 and unknown.stderr == "uavtrack service call: The passed service type is invalid\n"
    message = run_uavtrack(["service", "call", "/base_station/get_state", "lifecycle_msgs/msg/State"], graph)
    assert message.returncode == 1 and message.stderr == "uavtrack service call: The passed type is not a service\n"
    field = run_uavtrack(["service", "call", "/base_station/change_state", "lifecycle_msgs/srv/ChangeState",
                          "{transition: {number: 3}}"], graph)
    assert field.returncode == 1 and "Failed to populate field: " in field.stderr and "'transition.number'" in field.stderr
    absent = run_uavtrack(["service", "call", "/nobody/get_state", "lifecycle_msgs/srv/GetState", "--timeout", "2"],
                          graph)
    assert absent.returncode == 1 and absent.stdout == WAITING
    assert absent.stderr.startswith("uavtrack service call: service '/nobody/get_state' not available within 2 s"), absent


def test_topic_type_and_find(graph):
    kind = run_uavtrack_until(["topic", "type", "/target/estimate"], graph, lambda r: r.returncode == 0)
    assert kind.returncode == 0 and kind.stdout == "nav_msgs/msg/Odometry\n", kind
    absent = run_uavtrack(["topic", "type", "/no/such/topic", "--spin-time", "1"], graph)
    assert (absent.returncode, absent.stdout, absent.stderr) == (1, "", ""), absent
    # the base publishes the estimate and reads each UAV's odometry; the sim publishes the truth
    odometry = "/target/estimate\n/target/truth\n/uav1/odom\n/uav2/odom\n"
    found = run_uavtrack_until(["topic", "find", "nav_msgs/msg/Odometry"], graph, lambda r: r.stdout == odometry)
    assert found.returncode == 0 and found.stdout == odometry, found
    count = run_uavtrack_until(["topic", "find", "nav_msgs/msg/Odometry", "-c"], graph, lambda r: r.stdout == "4\n")
    assert count.stdout == "4\n", count
    none = run_uavtrack(["topic", "find", "std_msgs/msg/NoSuchType", "--spin-time", "1"], graph)
    assert none.returncode == 0 and none.stdout == ""


def test_param_load_applies_the_wildcard_then_the_nodes_own_section(graph, tmp_path):
    accepted = tmp_path / "accepted.yaml"
    accepted.write_text("/base_station:\n  ros__parameters:\n    absent_uavs: [1]\n")
    loaded = run_uavtrack(["param", "load", "/base_station", accepted, "--timeout", "60"], graph)
    assert (loaded.returncode, loaded.stdout, loaded.stderr) == (0, "Set parameter absent_uavs successful\n", ""), loaded

    mixed = tmp_path / "mixed.yaml"
    mixed.write_text("/**:\n  ros__parameters:\n    absent_uavs: [1]\n    uav:\n      turn_limit: 0.2\n"
                     "/base_station:\n  ros__parameters:\n    absent_uavs: [2]\n"
                     "/sim:\n  ros__parameters:\n    dt: 2.0\n")
    loaded = run_uavtrack(["param", "load", "/base_station", mixed, "--timeout", "60"], graph)
    assert loaded.returncode == 1, loaded          # one refused: exit 1 (ros2: 0)
    # the node's own section overrides the wildcard's value in place; the sim's section is not the base's
    assert loaded.stdout == "Set parameter absent_uavs successful\n", loaded
    assert loaded.stderr == "Set parameter uav.turn_limit failed: Trying to set a read-only parameter: uav.turn_limit.\n"
    value = run_uavtrack(["param", "get", "/base_station", "absent_uavs", "--timeout", "60"], graph)
    assert value.stdout == "Integer values are: [2]\n", value

    own_only = run_uavtrack(["param", "load", "/base_station", mixed, "--no-use-wildcard", "--timeout", "60"], graph)
    assert (own_only.returncode, own_only.stdout, own_only.stderr) == (0, "Set parameter absent_uavs successful\n", "")

    nothing = run_uavtrack(["param", "load", "/uav1/uav", accepted], graph)      # refused before any node starts
    assert nothing.returncode == 2 and nothing.stderr == (
        "uavtrack param load: Param file does not contain parameters for /uav1/uav, only for nodes: ['/base_station']\n")
    missing = run_uavtrack(["param", "load", "/base_station", tmp_path / "missing.yaml"], graph)
    assert missing.returncode == 2 and missing.stderr.endswith("missing.yaml: No such file or directory\n"), missing
    everyone = tmp_path / "everyone.yaml"
    everyone.write_text("/**:\n  ros__parameters:\n    absent_uavs: [1]\n")
    unknown = run_uavtrack(["param", "load", "/nobody", everyone, "--timeout", "2"], graph)
    assert unknown.returncode == 1 and unknown.stderr == "uavtrack param load: Node not found: '/nobody'\n", unknown
