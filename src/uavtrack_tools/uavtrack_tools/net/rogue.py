"""A rogue participant (``python -m uavtrack_tools.net.rogue``): plain rclpy on the run's domain, with
whatever transport its environment gives it (FASTRTPS_DEFAULT_PROFILES_FILE); the multi-host
harness's ``--rogue`` hosts run it (``rogues``), and the secure-transport tests on one host.

It listens to every topic of the contract and counts what it receives; with ``--inject K`` it
also steers UAV K the way the issue's attacker did: on every /clock tick k it publishes
geometry_msgs/QuaternionStamped yaw = pi on /uavK/cmd_heading stamped k and k + 1, and, since a
rogue that hears no clock must still try, every 50 ms one stamped for the next step of a cycle
over 1..steps. It prints ``rogue ready`` once its endpoints exist and, when stopped (SIGINT or
SIGTERM) or after ``--duration`` s, one JSON line (``rogue first message on TOPIC`` when the first
arrives): ``received`` per topic, ``published``, and the
most subscriptions its command publisher ever matched.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--uavs", type=int, default=2)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--inject", type=int, default=None, metavar="K")
    p.add_argument("--duration", type=float, default=600.0)
    args = p.parse_args()

    import rclpy
    from geometry_msgs.msg import QuaternionStamped
    from rclpy.node import Node

    from uavtrack_msgs_py import conversions, qos, topics

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append("SIGTERM"))
    signal.signal(signal.SIGINT, lambda *_: stop.append("SIGINT"))
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Node("rogue")
    received: dict[str, int] = {}
    state = {"published": 0, "matched": 0, "cycle": 0}
    publisher = None
    if args.inject is not None:
        publisher = node.create_publisher(QuaternionStamped, topics.uav_topic(args.inject - 1, topics.UAV_CMD_HEADING),
                                          qos.CONTROL)

    def inject(step: int) -> None:
        if publisher is not None and step >= 1:
            publisher.publish(conversions.command_message(math.pi, step, 1.0))
            state["published"] += 1

    def counter(name):
        def on_message(msg):
            if not received:
                print(f"rogue first message on {name}", flush=True)
            received[name] = received.get(name, 0) + 1
            if name == topics.CLOCK:
                k = round(msg.clock.sec + msg.clock.nanosec * 1e-9)
                inject(k)
                inject(k + 1)
        return on_message

    for name, type_name in topics.all_topics(args.uavs).items():
        if publisher is not None and name == publisher.topic_name:
            continue      # it would hear its own commands (rclpy delivers a process's own samples)
        module, _, cls = type_name.split("/")
        msg_type = getattr(__import__(f"{module}.msg", fromlist=[cls]), cls)
        node.create_subscription(msg_type, name, counter(name), qos.of_topic(name))

    def tick():
        state["cycle"] = state["cycle"] % args.steps + 1
        inject(state["cycle"])
        if publisher is not None:
            state["matched"] = max(state["matched"], publisher.get_subscription_count())

    node.create_timer(0.05, tick)
    print("rogue ready", flush=True)
    deadline = time.monotonic() + args.duration
    while not stop and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"received": received, "published": state["published"], "matched": state["matched"]}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
