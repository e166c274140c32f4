"""``uavtrack-fleet``: several UAV nodes in one process (the ROS 2 composition pattern).

Each UAV stays its own node ``/uavK/uav`` with its own parameters, logger, topics
and diagnostics, exactly as ``uavtrack-uav`` in namespace ``/uavK``; they share one
rclpy context (one DDS participant) and one executor. A container node
``/uav_fleet`` (rename it with ``-r uav_fleet:__node:=NAME``) holds the read-only
parameter ``uav_ids``, the UAVs it hosts:

    uavtrack-fleet --ros-args --params-file P -p use_sim_time:=true -p uav_ids:=[1,2,3]

Node-specific sections of a params file (``/uav2/uav: ros__parameters: ...``) reach
one UAV only (the orchestrator's respawn uses them for ``resume_*``). The process
exits when every UAV has finished; it exits 2 naming the parameter if ``uav_ids``
is missing, repeats an id or names a UAV the scenario does not have.

With ``use_sim_time``, the hosted nodes' clocks follow the container's one ``/clock``
subscription instead of one each (``share_clock``): the same time in every node,
with one callback per tick instead of one per UAV. Likewise the container holds the one
``/target/truth`` subscription and hands each truth to every hosted UAV (``share_truth``): one
message taken and deserialized per step instead of one per UAV (py-spy, 32-UAV fleet: 11% of the
process in the UAVs' truth callbacks, half of it building the same Odometry 32 times). The container
knows no scenario: it subscribes to both truth topics (``/targets/truth`` of a many-targets graph), of
which the sim publishes one.
"""

from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2

from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py import endpoints, qos, topics
from uavtrack_msgs_py.parameters import declare_checked
from uavtrack_msgs_py.runtime import run_nodes
from uavtrack_uav.node import UavNode, read_targets, read_truth

CONTAINER_NAME = "uav_fleet"


def hosted_ids(container: Node) -> list[int]:
    """The container's ``uav_ids``: distinct positive integers (the UAV nodes check them against N)."""
    ids = declare_checked(container, "uav_ids", Parameter.Type.INTEGER_ARRAY, ParameterDescriptor(
        name="uav_ids", type=ParameterType.PARAMETER_INTEGER_ARRAY, read_only=True,
        description="the UAVs this process hosts, one node /uavK/uav each",
        additional_constraints="non-empty integer array of distinct UAV ids in [1, N]"))
    ids = list(ids or [])
    if not ids:
        raise ScenarioError("parameter 'uav_ids' is required: the UAVs to host, e.g. -p uav_ids:=[1,2,3]", "uav_ids")
    if len(set(ids)) != len(ids) or min(ids) < 1:
        raise ScenarioError(f"parameter 'uav_ids' must list distinct UAV ids >= 1, got {ids}", "uav_ids")
    return ids


def share_clock(container: Node, node: Node) -> bool:
    """Drive ``node``'s ROS clock from ``container``'s time source (its ``/clock`` subscription) and drop
    ``node``'s own, if both nodes have the same ``use_sim_time``; whether it did.

    rclpy gives every node a time source of its own, with its own ``/clock`` subscription under sim time:
    in a 32-UAV fleet, 32 subscriptions and 32 callbacks for every tick (``_time_source`` is rclpy's)."""
    sim_time = container.get_parameter("use_sim_time").value
    if node.get_parameter("use_sim_time").value != sim_time:
        return False
    node._time_source.detach_node()             # destroys its /clock subscription, if any
    container._time_source.attach_clock(node.get_clock())
    return True


def share_truth(container: Node, nodes: list[UavNode]) -> None:
    """One raw subscription per truth topic on ``container``: each truth read once and handed to every
    configured one of ``nodes`` (``take_truth``, in order) whose graph it belongs to."""

    def on_truth(data: bytes, multi: bool) -> None:
        configured = [node for node in nodes if getattr(node, "configured", True) and getattr(node, "multi", False) == multi]
        if not configured:
            return
        truth = (read_targets if multi else read_truth)(container, data, configured[0].dt)
        if truth is not None:
            for node in configured:
                node.take_truth(*truth)

    endpoints.subscription(container, Odometry, topics.TARGET_TRUTH, lambda d: on_truth(d, False), qos.CONTROL,
                           raw=True)
    endpoints.subscription(container, PointCloud2, topics.TARGETS_TRUTH, lambda d: on_truth(d, True), qos.CONTROL,
                           raw=True)


def fleet_nodes():
    container = Node(CONTAINER_NAME)
    yield container
    ids = hosted_ids(container)
    container.get_logger().info(f"hosting UAVs {ids} in one process")
    hosted: list[UavNode] = []
    for uav_id in ids:
        node = UavNode(namespace=f"/uav{uav_id}", subscribe_truth=False)
        share_clock(container, node)
        hosted.append(node)
        yield node
    share_truth(container, hosted)


def main(args=None) -> int:
    return run_nodes(fleet_nodes, args)


if __name__ == "__main__":
    sys.exit(main())
