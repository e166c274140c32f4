"""uavtrack_tools: everything around the graph, in rooms layered top to bottom (``lint-imports`` checks
that nothing imports upwards, imports inside functions included):

- ``cli``: the ``uavtrack`` command, one module per verb family;
- ``net``: network namespaces, link faults, DDS networking, the multi-host run;
- ``run``: ``run_system``: options, the run's phases, supervision, monitor, summary, processes;
- ``live`` (the Foxglove view), ``secure`` (the TLS transport), ``introspection`` (the topic, node and
  param verbs): independent of each other;
- ``bag``: the bag library (rosbag2's MCAP layout);
- ``ros`` (what every tool shares about the ROS graph) and ``argtypes`` (argparse value types).

Below them all: the nodes, ``uavtrack_msgs_py`` (the interface contract) and ``uavtrack_core``.
"""
