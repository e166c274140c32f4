<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uavtrack_tools</name>
  <version>0.1.0</version>
  <description>Everything around the uavtrack graph: the uavtrack command (ros2cli-style verbs), the orchestrator's library, the lifecycle manager node, bags in rosbag2's MCAP layout, the Foxglove bridge, secure and multi-host runs, Monte-Carlo studies on Dask.</description>
  <maintainer email="maintainers@uavtrack.org">uavtrack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>uavtrack_core</exec_depend>
  <exec_depend>uavtrack_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- no rosdep key; installed with pip (docs/deployment.md): mcap (comes with mcap-ros2-support), lz4, zstandard, foxglove-sdk, dask[distributed], pyarrow -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
