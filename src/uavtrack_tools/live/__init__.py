"""``uavtrack live``: the graph's topics, as they happen, on a Foxglove WebSocket server.

- ``forwarder.LiveForwarder``: the foxglove-sdk side (channels, the late viewer's latched samples, time).
- ``server.LiveBridge``: the ROS side (raw subscriptions to every topic, appearing and vanishing).
- ``command``: the ``uavtrack live`` command; ``launch``: how ``run_system.py --live`` starts it.
"""
