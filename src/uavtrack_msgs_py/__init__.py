"""uavtrack_msgs_py: the interface contract of the uavtrack graph in one place.

Topic names and frames (``topics``), QoS profiles (``qos``), step stamps
(``stamps``), conversions between the core's numbers and standard ROS messages
(``conversions``, ``diagnostics``, ``markers``) and the declared node parameters
(``parameters``). Only standard common_interfaces types are used, so a stock ROS 2
install can echo, plot and record every topic.
"""
