"""The live server inside the orchestrator, fed by the bag recorder's subscriptions (``--live`` of a
recorded run).

The run already holds one raw subscription per topic (the recorder's, which the monitor shares); the
live server forwards the bytes each one delivers (``BagRecorder.listen``) instead of subscribing again.
Measured (scripts/benchmark_live.py): ``uavtrack live`` as a process of its own, a second reader of every
topic on a second DDS participant, slowed the 2-UAV lockstep loop by 17% with nobody connected and by 30%
with a viewer; every publisher in the lockstep chain sends each sample to one reader more.
"""

from __future__ import annotations

from uavtrack_tools.live.bridge import CLOCK_TOPIC, DEFAULT_LATCHED_DEPTH, clock_nanoseconds
from uavtrack_tools.live.forwarder import LiveForwarder, open_server
from uavtrack_tools.ros.msgdefs import UnknownMessageType


class RecorderLiveView:
    """Advertises each topic ``recorder`` subscribes to and forwards its messages; attach before
    ``recorder.start()`` (the contract's topics are subscribed there). Log times are the last /clock."""

    def __init__(self, recorder, host: str, port: int):
        import foxglove

        self.forwarder = LiveForwarder(foxglove.Context())
        self.server = open_server(self.forwarder, host, port, sim_time=True)
        self.recorder = recorder
        self.sim_time_ns = 0
        previous = recorder.on_subscribed

        def on_subscribed(topic: str, type_name: str, qos) -> None:
            if previous is not None:
                previous(topic, type_name, qos)
            self._follow(topic, type_name, qos)

        recorder.on_subscribed = on_subscribed

    def _follow(self, topic: str, type_name: str, qos) -> None:
        from rclpy.qos import DurabilityPolicy

        latched = DEFAULT_LATCHED_DEPTH if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else 0
        try:
            self.forwarder.advertise(topic, type_name, latched)
        except UnknownMessageType:
            return                      # the recorder has its definition; nothing else can lack it
        forward = self.forwarder.forward
        if topic == CLOCK_TOPIC:
            def on_clock(data: bytes) -> None:
                self.sim_time_ns = clock_nanoseconds(data)
                forward(topic, data, self.sim_time_ns)
                self.server.broadcast_time(self.sim_time_ns)
            self.recorder.listen(topic, on_clock)
        else:
            self.recorder.listen(topic, lambda data: forward(topic, data, self.sim_time_ns))

    def close(self) -> None:
        self.forwarder.close()
        self.server.stop()
