<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uavtrack_bringup</name>
  <version>0.1.0</version>
  <description>Bringing up the uavtrack graph: launch files (Python and XML), the installed scenario params file, the Foxglove layout and the orchestrator run_system.</description>
  <maintainer email="maintainers@uavtrack.org">uavtrack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>uavtrack_core</exec_depend>
  <exec_depend>uavtrack_sim</exec_depend>
  <exec_depend>uavtrack_uav</exec_depend>
  <exec_depend>uavtrack_base</exec_depend>
  <exec_depend>uavtrack_tools</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
