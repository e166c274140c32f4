#!/usr/bin/env python3
"""The messaging yardstick of ``benchmark_system.py``: uavtrack's lockstep loop with no tracking work.

The same topics, message types, QoS, per-step traffic and handshake as the real graph, built by the
same conversion functions from constant values, in the same process layout and with the same
executor, but no truth model, EKF, controller or UAV agent. Roles, one per process:

  bare_loop.py sim  --uavs N --steps S     /clock, /target/truth, /visualization; step k+1 on estimate k
  bare_loop.py uavs --uavs N --ids 1,2,..  per UAV a node /uavK/uav: on truth k and cmd k, odom and
                                           measurement k (several ids: one truth subscription for all)
  bare_loop.py base --uavs N --steps S     on every UAV's odom and measurement of k: estimate k,
                                           commands k+1, /diagnostics (N+1 statuses), /visualization

The base starts (estimate 0, commands 1) once every UAV's odometry of step 0 is in and the sim
subscribes to the estimate, and prints one JSON line ``{"steps": S, "loop_s": ...}`` (first to last
estimate) when done. Every process exits after the last step.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def build(args):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    from uavtrack_msgs_py import conversions, diagnostics, endpoints, markers, qos, topics
    from uavtrack_msgs_py.cdr import CdrReader
    from uavtrack_msgs_py.runtime import wait_for_acknowledgements
    from uavtrack_msgs_py.stamps import nanoseconds_step, stamp_step

    n, steps, dt = args.uavs, args.steps, 1.0
    state = np.array([1000.0, -1000.0, -15.0, 15.0])
    covariance = np.diag([100.0, 100.0, 25.0, 25.0])

    class Sim(Node):
        def __init__(self):
            super().__init__("sim")
            self.done = Future()
            self.clock = endpoints.publisher(self, Clock, topics.CLOCK, qos.CLOCK)
            self.truth = endpoints.publisher(self, Odometry, topics.TARGET_TRUTH, qos.CONTROL)
            self.viz = endpoints.publisher(self, MarkerArray, topics.VISUALIZATION, qos.VISUALIZATION)
            # raw, its header's stamp only, as the real sim reads it
            endpoints.subscription(self, Odometry, topics.TARGET_ESTIMATE, self.on_estimate, qos.CONTROL, raw=True)
            self.k = 0
            self.publish_step()

        def publish_step(self):
            self.clock.publish(conversions.clock_cdr(self.k, dt))
            self.truth.publish(conversions.truth_cdr(state, self.k, dt))
            self.viz.publish(markers.target_markers_cdr(state, self.k, dt))

        def on_estimate(self, data):
            if nanoseconds_step(CdrReader(data).header()[0], dt) != self.k:
                return
            if self.k >= steps:
                self.done.set_result(0)
                return
            self.k += 1
            self.publish_step()

    class Uav(Node):
        def __init__(self, uav_id, subscribe_truth=True):
            super().__init__("uav", namespace=f"/uav{uav_id}")
            self.index = uav_id - 1
            self.done = Future()
            self.odom = endpoints.publisher(self, Odometry, topics.UAV_ODOM, qos.CONTROL)
            self.meas = endpoints.publisher(self, Vector3Stamped, topics.UAV_MEASUREMENT, qos.CONTROL)
            self.diag = endpoints.publisher(self, DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
            # raw, as the UAV node: the step read from the serialized message
            if subscribe_truth:
                endpoints.subscription(self, Odometry, topics.TARGET_TRUTH, self.on_truth, qos.CONTROL, raw=True)
            endpoints.subscription(self, QuaternionStamped, topics.UAV_CMD_HEADING, self.on_command, qos.CONTROL,
                                   raw=True)
            self.dt = dt
            self.k, self.truths, self.commands = 0, set(), set()
            self.publish_odometry()

        def publish_odometry(self):
            self.odom.publish(conversions.uav_odometry_cdr(self.index, (250.0, 250.0), 0.5, 10.0, self.k, dt))

        def on_truth(self, data):
            self.take_truth(*conversions.truth_from_cdr(data, dt))

        def take_truth(self, _state, k):       # a fleet's shared truth (uavtrack_uav.fleet.share_truth)
            self.truths.add(k)
            self.try_fly()

        def on_command(self, data):
            self.commands.add(conversions.command_from_cdr(data, dt)[1])
            self.try_fly()

        def try_fly(self):
            while self.k + 1 in self.truths and self.k + 1 in self.commands:
                self.k += 1
                self.publish_odometry()
                self.meas.publish(conversions.measurement_cdr(self.index, 2000.0, 5.0, self.k, dt))
                if self.k >= steps:
                    # as every uavtrack node: a writer destroyed with samples in flight loses them (a
                    # bare base once waited for ever for a last measurement so lost)
                    wait_for_acknowledgements(self, [self.odom, self.meas], 5.0)
                    self.done.set_result(0)

    class Base(Node):
        def __init__(self):
            super().__init__("base_station")
            self.done = Future()
            self.estimate = endpoints.publisher(self, Odometry, topics.TARGET_ESTIMATE, qos.CONTROL)
            self.diag = endpoints.publisher(self, DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
            self.viz = endpoints.publisher(self, MarkerArray, topics.VISUALIZATION, qos.VISUALIZATION)
            self.cmds = [endpoints.publisher(self, QuaternionStamped, topics.uav_topic(i, topics.UAV_CMD_HEADING),
                                             qos.CONTROL) for i in range(n)]
            self.have = {}
            for i in range(n):
                endpoints.subscription(self, Odometry, topics.uav_topic(i, topics.UAV_ODOM),
                                       lambda m, i=i: self.on_data(i, "odom", m), qos.CONTROL)
                endpoints.subscription(self, Vector3Stamped, topics.uav_topic(i, topics.UAV_MEASUREMENT),
                                       lambda m, i=i: self.on_data(i, "meas", m), qos.CONTROL)
            self.k = -1
            self.first = self.last = None
            self.timer = self.create_timer(0.02, self.try_start)

        def on_data(self, i, kind, msg):
            k = stamp_step(msg.header.stamp, dt)
            self.have.setdefault(k, set()).add((i, kind))
            if self.k < 0:
                self.try_start()
            elif k == self.k + 1 and len(self.have[k]) == 2 * n:
                self.close_step(k)

        def try_start(self):
            if self.k < 0 and len(self.have.get(0, ())) == n and self.estimate.get_subscription_count() >= 1:
                self.timer.cancel()
                self.close_step(0)

        def close_step(self, k):
            self.have.pop(k, None)
            self.k = k
            self.estimate.publish(conversions.estimate_cdr(state, covariance, k, dt))
            now = time.monotonic()
            self.first = now if self.first is None else self.first
            self.last = now
            if k < steps:
                for pub in self.cmds:
                    pub.publish(conversions.command_cdr(0.5, k + 1, dt))
            statuses = [diagnostics.status(diagnostics.FILTER_STATUS, diagnostics.OK, "bare", {"step": k})]
            statuses += [diagnostics.status(diagnostics.link_status_name(i), diagnostics.OK, "ok",
                                            {"last_step": k, "staleness_steps": 0}) for i in range(n)]
            self.diag.publish(diagnostics.diagnostics_cdr(k, dt, statuses))
            self.viz.publish(markers.base_markers_cdr(state, covariance, np.zeros((n, 2)), np.zeros(n), k, dt))
            if k >= steps:
                print(json.dumps({"steps": steps, "loop_s": self.last - self.first}), flush=True)
                wait_for_acknowledgements(self, [self.estimate], 5.0)
                self.done.set_result(0)
            elif len(self.have.get(k + 1, ())) == 2 * n:
                self.close_step(k + 1)

    if args.role == "sim":
        yield Sim()
    elif args.role == "base":
        yield Base()
    elif len(args.ids) == 1:
        yield Uav(args.ids[0])
    else:       # a fleet: one /target/truth subscription for its UAVs, as the real fleet
        from uavtrack_uav.fleet import share_truth

        uavs = [Uav(uav_id, subscribe_truth=False) for uav_id in args.ids]
        yield from uavs
        share_truth(uavs[0], uavs)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("role", choices=("sim", "uavs", "base"))
    parser.add_argument("--uavs", type=int, required=True)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--ids", type=lambda s: [int(v) for v in s.split(",")], default=[])
    args, ros_args = parser.parse_known_args()
    from uavtrack_msgs_py.runtime import run_nodes

    return run_nodes(lambda: build(args), [sys.argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
