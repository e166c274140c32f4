"""uavtrack_sim: the world node (target truth, illuminator, ``/clock`` in lockstep and realtime): ``node``.

A thin node over ``uavtrack_core``; topics, QoS and conversions come from ``uavtrack_msgs_py``.
"""
