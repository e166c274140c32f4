"""uavtrack_base: the base station node (EKF plus centralized heading controller): ``node``, with the
team's view of the UAVs (``fleet``), its health checks (``health``) and input validation (``validation``).

A thin node over ``uavtrack_core``; topics, QoS and conversions come from ``uavtrack_msgs_py``.
"""
