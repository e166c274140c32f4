"""Launch the uavtrack graph: the sim, the UAVs (a node each, or fleet processes) and the base station as
managed nodes with one params file, brought to active by uavtrack's lifecycle manager.

    ros2 launch uavtrack_bringup uavtrack.launch.py uavs:=4 controller:=mem seed:=3

The arguments are ``uavtrack_bringup.launch_graph.ARGUMENTS`` (``ros2 launch ... --show-args``). The
processes are those ``run_system`` starts (``uavtrack_tools.run.layout``); at the end of the run the
lifecycle manager shuts the nodes down, and the launch ends once every process of the graph has exited."""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.logging import launch_config
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node

from uavtrack_bringup.launch_graph import ARGUMENTS, launch_graph


def _process_action(process, params_file):
    """A LifecycleNode for a process that is one managed node, a Node for a fleet process."""
    common = dict(package=process.package, executable=process.executable, output="screen",
                  ros_arguments=process.ros_arguments(params_file))
    if process.node_name is not None:
        return LifecycleNode(name=process.node_name, namespace=process.namespace, **common)
    return Node(**common)


def _graph(context):
    values = {name: LaunchConfiguration(name).perform(context) for name, _default, _text in ARGUMENTS}
    graph = launch_graph(values, Path(launch_config.log_dir))
    actions = [_process_action(process, graph.params_file) for process in graph.processes]
    running = {id(action) for action in actions}

    def exited(event, _context):
        """Once every process of the graph has exited (the run is over, or they died), the launch ends."""
        running.discard(id(event.action))
        return [] if running else [LogInfo(msg="uavtrack: every process of the graph has exited"),
                                   EmitEvent(event=Shutdown(reason="the graph has exited"))]

    manager = Node(package="uavtrack_tools", executable="lifecycle_manager", name="lifecycle_manager",
                   output="screen", parameters=[str(graph.params_file), {
                       "node_names": graph.managed_nodes, "autostart": graph.autostart,
                       "startup_timeout": graph.startup_timeout}])
    handlers = [RegisterEventHandler(OnProcessExit(target_action=action, on_exit=exited)) for action in actions]
    return [LogInfo(msg=f"uavtrack: params file {graph.params_file}"), *actions, manager, *handlers]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, default, text in ARGUMENTS] + [OpaqueFunction(function=_graph)])
