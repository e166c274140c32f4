<launch>
  <!-- The graph of uavtrack.launch.py in the XML frontend: the same arguments (a test keeps them equal),
       passed on to it, so both files start the same processes.
       ros2 launch uavtrack_bringup uavtrack.launch.xml uavs:=4 controller:=mem -->
  <arg name="params_file" default="" description="scenario params file (ROS 2 params-file format); default: the installed paper scenario"/>
  <arg name="uavs" default="" description="number of UAVs (the default formation); default: the params file's"/>
  <arg name="controller" default="" description="heading controller (none, osa, mem, ...); default: the params file's"/>
  <arg name="seed" default="" description="the run's seed (every random stream is spawned from it); default: the params file's"/>
  <arg name="steps" default="" description="number of steps; default: the params file's"/>
  <arg name="mode" default="" description="time mode (lockstep or realtime); default: the params file's"/>
  <arg name="rate" default="" description="realtime rate factor (steps of dt per dt / rate wall seconds); default: the params file's"/>
  <arg name="architecture" default="" description="team.architecture: centralized (a base station) or decentralized (no base station); default: the params file's"/>
  <arg name="links" default="" description="team.links of a decentralized team (full, ring or range); default: the params file's"/>
  <arg name="use_sim_time" default="true" description="the UAVs and the base follow the sim's /clock (true or false)"/>
  <arg name="uav_processes" default="" description="UAV processes: N for a process per UAV, fewer for fleet processes; default: the run_system default for the machine"/>
  <arg name="autostart" default="true" description="the lifecycle manager brings every node to active at once (true or false)"/>
  <arg name="startup_timeout" default="60.0" description="seconds the lifecycle manager waits for the graph to come up"/>
  <include file="$(find-pkg-share uavtrack_bringup)/launch/uavtrack.launch.py">
    <arg name="params_file" value="$(var params_file)"/>
    <arg name="uavs" value="$(var uavs)"/>
    <arg name="controller" value="$(var controller)"/>
    <arg name="seed" value="$(var seed)"/>
    <arg name="steps" value="$(var steps)"/>
    <arg name="mode" value="$(var mode)"/>
    <arg name="rate" value="$(var rate)"/>
    <arg name="architecture" value="$(var architecture)"/>
    <arg name="links" value="$(var links)"/>
    <arg name="use_sim_time" value="$(var use_sim_time)"/>
    <arg name="uav_processes" value="$(var uav_processes)"/>
    <arg name="autostart" value="$(var autostart)"/>
    <arg name="startup_timeout" value="$(var startup_timeout)"/>
  </include>
</launch>
