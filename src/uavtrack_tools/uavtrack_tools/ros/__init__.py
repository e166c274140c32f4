"""What every tool shares about the ROS graph: a short-lived session (``session``), graph queries
(``graph``), topic discovery and raw subscriptions (``discovery``), message definitions (``msgdefs``), the
ament index of interface packages (``interfaces``), QoS adaptation and its YAML form (``qos``), polling
without a wait set (``polling``), domains and the discovery environment (``domains``), Fast DDS shared
memory (``shm``), messages from YAML values (``message_values``) and the fleet layout (``layout``).

The bottom room: it uses rclpy, the message packages and ``uavtrack_msgs_py``, nothing of the other rooms.
"""
