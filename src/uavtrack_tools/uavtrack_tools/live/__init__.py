"""``uavtrack live``: the graph's topics, as they happen, on a Foxglove WebSocket server.

- ``forwarder``: the foxglove-sdk side (channels, the late viewer's latched samples, time).
- ``bridge``: the ROS side (raw subscriptions to every topic, appearing and vanishing).
- ``recorder_view``: the same view fed by a recorder's subscriptions (a recorded run).
- ``server``: ``uavtrack live`` itself.

Uses ``ros``; the run's live branch is ``run.live``.
"""
