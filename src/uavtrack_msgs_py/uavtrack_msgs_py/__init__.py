"""uavtrack_msgs_py: the interface contract of the uavtrack graph in one place.

Topic names and frames (``topics``), QoS profiles (``qos``), step stamps
(``stamps``), conversions between the core's numbers and standard ROS messages
(``conversions``, ``diagnostics``, ``markers``; ``clouds`` for the many-targets graph's PointCloud2 lists) and the declared node parameters
(``parameters``), CDR fast paths for the hot topics (``cdr``), endpoint lists (``endpoints``) and what
every node process shares at run time (``runtime``: start gate, executor, fault injection; ``hostcheck``:
a secure process's refusal of another host's certificate). Only
standard common_interfaces types are used, so a stock ROS 2 install can echo, plot and record every topic.

Uses rclpy, the message packages and ``uavtrack_core``; the nodes and the tools use it.
"""
