<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uavtrack_sim</name>
  <version>0.1.0</version>
  <description>The uavtrack sim node: the target's truth, the radar illuminator at the origin and the simulated clock.</description>
  <maintainer email="maintainers@uavtrack.org">uavtrack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>uavtrack_core</exec_depend>
  <exec_depend>uavtrack_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
