"""uavtrack_uav: one node per UAV (namespace /uavN): ``node``; ``fleet``, a process hosting many UAV
nodes (one DDS participant); ``failsafe`` (what a UAV flies without commands) and ``faults``.

A thin node over ``uavtrack_core``; topics, QoS and conversions come from ``uavtrack_msgs_py``.
"""
