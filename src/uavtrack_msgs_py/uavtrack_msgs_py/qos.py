"""QoS of every topic, chosen on purpose.

* The control loop (truth, UAV odometry and measurements, heading commands, the
  estimate): reliable, transient-local, keep-last 100. One message per step, each
  of which the filter, the lockstep handshake and the bag need; transient-local
  means a node or recorder that matches a moment late still receives the recent
  samples (no start-up race), and it stays compatible with volatile subscribers
  such as ``topic echo``. The depth of 100 steps is the slack a slow reader (a
  recorder under load) has before a keep-last writer would overwrite a sample it
  has not acknowledged. At one message per step, reliability costs nothing.
* ``/clock``: the same. rclpy's time source subscribes best-effort, volatile,
  depth 1 (it wants only the newest time), which this writer serves; being
  transient-local, the first ticks reach a recorder that matched a moment late.
* ``/diagnostics``: reliable, transient-local, keep-last 100: it carries the full
  covariance every step, which a late-matching recorder must not miss; volatile
  subscribers (the ROS convention for /diagnostics) are still served.
* ``/visualization``: reliable, transient-local, keep-last 100 (latched for a
  viewer that opens late, which replays to the newest markers; a reliable writer
  serves best-effort viewers too).
* ROS's own ``/rosout`` and ``/parameter_events`` (every node writes them): as rcl offers them, so a
  recorder that subscribes before the nodes start is matched (``ROS_TOPICS``).
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events

from . import topics

CONTROL_DEPTH = 100

CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=CONTROL_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK = CONTROL
DIAGNOSTICS = CONTROL
VISUALIZATION = CONTROL


def of_topic(name: str) -> QoSProfile:
    """The QoS the publishers of the graph's topic ``name`` offer (absolute name, as ``topics.all_topics``)."""
    special = {topics.CLOCK: CLOCK, topics.DIAGNOSTICS: DIAGNOSTICS, topics.VISUALIZATION: VISUALIZATION}
    return special.get(name, CONTROL)


#: rcl's rosout publisher: reliable, transient-local, keep-last 1000, lifespan 10 s (rcl/logging_rosout.h)
ROSOUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL, lifespan=Duration(seconds=10))
PARAMETER_EVENTS = qos_profile_parameter_events
#: rcl_lifecycle's transition events, as it offers them (rmw's default: reliable, volatile, keep last 10)
TRANSITION_EVENT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
#: the topics rcl itself publishes in every graph, with their types and the QoS rcl offers
ROS_TOPICS = {"/rosout": ("rcl_interfaces/msg/Log", ROSOUT),
              "/parameter_events": ("rcl_interfaces/msg/ParameterEvent", PARAMETER_EVENTS)}
