"""A small graph for the tools' tests, run as its own process.

  --latched N     publish N std_msgs/String on /latched (reliable, transient_local, depth N) at once
  --odom N        after a subscriber matches /odom, publish N nav_msgs/Odometry (reliable, keep_all)
  --chatter N     likewise N std_msgs/String on /chatter (best_effort sensor-data QoS is NOT used:
                  reliable volatile, depth 1000)
  --rate HZ       publish /odom continuously at HZ instead (for echo/hz); once a subscriber
                  has matched, prints 'sent K' every 50 messages (K counted from the match)
  --name NAME     node name (several processes can run)
Prints 'ready' once its publishers exist and 'published' once every subscriber has acknowledged
the counted messages (so they have been delivered); then keeps running until SIGINT/SIGTERM.
"""

import argparse
import signal
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String


def odometry(i: int) -> Odometry:
    message = Odometry()
    message.header.frame_id = "map"
    message.header.stamp.sec = i
    message.child_frame_id = f"uav{i % 3}"
    message.pose.pose.position.x = float(i)
    message.pose.pose.orientation.w = 1.0
    message.twist.twist.linear.y = -float(i)
    message.pose.covariance[0] = 0.5
    return message


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--latched", type=int, default=0)
    parser.add_argument("--odom", type=int, default=0)
    parser.add_argument("--chatter", type=int, default=0)
    parser.add_argument("--rate", type=float, default=0.0)
    parser.add_argument("--name", default="test_publisher")
    parser.add_argument("--namespace", default="/")
    args = parser.parse_args()

    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *a: stop.append(True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(args.name, namespace=args.namespace)
    try:
        reliable_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        odom = node.create_publisher(Odometry, "odom", reliable_all)
        chatter = node.create_publisher(String, "chatter", QoSProfile(depth=1000))
        if args.latched:
            latched = node.create_publisher(String, "latched", QoSProfile(
                depth=args.latched, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
            for i in range(args.latched):
                latched.publish(String(data=f"latched {i}"))
        print("ready", flush=True)
        if args.rate:
            period = 1.0 / args.rate
            next_time, i, sent = time.monotonic(), 0, -1
            while not stop:
                odom.publish(odometry(i))
                i += 1
                if sent < 0 and odom.get_subscription_count() > 0:
                    sent = 0
                if sent >= 0:
                    sent += 1
                    if sent % 50 == 0:
                        print(f"sent {sent}", flush=True)
                next_time += period
                rclpy.spin_once(node, timeout_sec=max(0.0, next_time - time.monotonic()))
                while not stop and time.monotonic() < next_time:
                    time.sleep(max(0.0, next_time - time.monotonic()))
            return 0
        if args.odom or args.chatter:
            while not stop and ((args.odom and odom.get_subscription_count() == 0)
                                or (args.chatter and chatter.get_subscription_count() == 0)):
                rclpy.spin_once(node, timeout_sec=0.05)
            for i in range(max(args.odom, args.chatter)):
                if i < args.odom:
                    odom.publish(odometry(i))
                if i < args.chatter:
                    chatter.publish(String(data=f"chatter {i}"))
            # reliable writers: acknowledged by every matched reader means delivered to it
            while not stop and not all(pub.wait_for_all_acked(Duration(seconds=1.0)) for pub in (odom, chatter)):
                pass
            print("published", flush=True)
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.1)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
