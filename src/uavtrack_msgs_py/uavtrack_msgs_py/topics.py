"""Topic names, message types and frames of the uavtrack graph.

UAVs are numbered from 1 in names (namespace ``/uav1`` ... ``/uavN``) and from 0 in
the core's arrays (index ``i`` is namespace ``/uav{i+1}``).
"""

from __future__ import annotations

CLOCK = "/clock"                      # rosgraph_msgs/Clock, sim -> all (simulated time)
TARGET_TRUTH = "/target/truth"        # nav_msgs/Odometry, sim -> UAVs (the world; the base never reads it)
TARGET_ESTIMATE = "/target/estimate"  # nav_msgs/Odometry with covariance blocks, base -> all; closes a lockstep step
DIAGNOSTICS = "/diagnostics"          # diagnostic_msgs/DiagnosticArray, base -> all (NIS, trace P, latency, staleness, full P)
VISUALIZATION = "/visualization"      # visualization_msgs/MarkerArray, sim (target) and base (estimate, UAVs)
# many targets (``Scenario.multi_target``) in place of /target/truth, /target/estimate, uavN/measurement:
TARGETS_TRUTH = "/targets/truth"      # sensor_msgs/PointCloud2 (x, y, z, vx, vy, id), sim -> UAVs
TARGETS_TRACKS = "/targets/tracks"    # sensor_msgs/PointCloud2 (state, id, confirmed, P), base -> all; closes a step

UAV_ODOM = "odom"                     # nav_msgs/Odometry, UAV -> base (relative to the UAV's namespace)
UAV_MEASUREMENT = "measurement"       # geometry_msgs/Vector3Stamped: x = tau [m], y = f [m/s], z = 0
UAV_CMD_HEADING = "cmd_heading"       # geometry_msgs/QuaternionStamped: commanded yaw, stamp = the step it is for
UAV_ECHOES = "echoes"                 # sensor_msgs/PointCloud2 (tau, doppler): the step's echoes, no identity
# the decentralized team (no base station; uavtrack_msgs_py.peers)
UAV_ESTIMATE = "estimate"             # nav_msgs/Odometry with covariance blocks: the UAV's own estimate; closes its step
UAV_PEER = "peer"                     # sensor_msgs/PointCloud2 (sender, step, tau, doppler, x, y, heading): records
UAV_INTENT = "intent"                 # sensor_msgs/PointCloud2 (sender, step, round, x, y, heading): one intent

MAP_FRAME = "map"
TARGET_FRAME = "target"

TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    TARGET_TRUTH: "nav_msgs/msg/Odometry",
    TARGET_ESTIMATE: "nav_msgs/msg/Odometry",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    VISUALIZATION: "visualization_msgs/msg/MarkerArray",
    UAV_ODOM: "nav_msgs/msg/Odometry",
    UAV_MEASUREMENT: "geometry_msgs/msg/Vector3Stamped",
    UAV_CMD_HEADING: "geometry_msgs/msg/QuaternionStamped",
    TARGETS_TRUTH: "sensor_msgs/msg/PointCloud2",
    TARGETS_TRACKS: "sensor_msgs/msg/PointCloud2",
    UAV_ECHOES: "sensor_msgs/msg/PointCloud2",
    UAV_ESTIMATE: "nav_msgs/msg/Odometry",
    UAV_PEER: "sensor_msgs/msg/PointCloud2",
    UAV_INTENT: "sensor_msgs/msg/PointCloud2",
}

#: the topics of one graph only: the single target's, the many targets' (``clouds``)
SINGLE_TARGET_ONLY = (TARGET_TRUTH, TARGET_ESTIMATE, UAV_MEASUREMENT)
MULTI_TARGET_ONLY = (TARGETS_TRUTH, TARGETS_TRACKS, UAV_ECHOES)


def uav_namespace(index: int) -> str:
    """Namespace of UAV ``index`` (0-based): ``/uav{index+1}``."""
    return f"/uav{index + 1}"


def uav_topic(index: int, name: str) -> str:
    """Absolute name of a UAV topic, e.g. ``uav_topic(0, UAV_ODOM) == '/uav1/odom'``."""
    return f"{uav_namespace(index)}/{name}"


def uav_frame(index: int) -> str:
    """Body frame of UAV ``index``: ``uav{index+1}/base_link``."""
    return f"uav{index + 1}/base_link"


def uav_index_from_namespace(namespace: str) -> int | None:
    """0-based index of a ``/uavK`` namespace, or None if it is not of that form."""
    name = namespace.strip("/")
    if name.startswith("uav") and name[3:].isdigit() and int(name[3:]) >= 1:
        return int(name[3:]) - 1
    return None


#: the lifecycle state changes every managed node publishes (rcl_lifecycle's topic, ``NODE/transition_event``)
TRANSITION_EVENT_TYPE = "lifecycle_msgs/msg/TransitionEvent"


def transition_event(node_name: str) -> str:
    """The transition-event topic of the managed node ``node_name`` (fully qualified: ``/uav1/uav``)."""
    return f"{node_name}/transition_event"


def truth_topic(multi_target: bool) -> str:
    """The sim's truth: ``/targets/truth`` in a many-targets graph, else ``/target/truth``."""
    return TARGETS_TRUTH if multi_target else TARGET_TRUTH


def step_topic(multi_target: bool) -> str:
    """The base's message that closes a step (the sim advances on it, the orchestrator counts it):
    ``/targets/tracks`` in a many-targets graph, else ``/target/estimate``."""
    return TARGETS_TRACKS if multi_target else TARGET_ESTIMATE


def measurement_topic(multi_target: bool) -> str:
    """A UAV's measurement topic (relative): ``echoes`` in a many-targets graph, else ``measurement``."""
    return UAV_ECHOES if multi_target else UAV_MEASUREMENT


def team_topics(n_uavs: int) -> dict[str, str]:
    """Every topic of an N-UAV decentralized graph (no base station: no estimate, command or measurement)."""
    topics = {name: TYPES[name] for name in (CLOCK, TARGET_TRUTH, DIAGNOSTICS, VISUALIZATION)}
    for i in range(n_uavs):
        for rel in (UAV_ODOM, UAV_ESTIMATE, UAV_PEER, UAV_INTENT):
            topics[uav_topic(i, rel)] = TYPES[rel]
    return topics


def all_topics(n_uavs: int, multi_target: bool = False) -> dict[str, str]:
    """Every topic of an N-UAV graph with its type (``multi_target``: the many-targets graph's)."""
    skip = SINGLE_TARGET_ONLY if multi_target else MULTI_TARGET_ONLY
    topics = {name: kind for name, kind in TYPES.items() if name.startswith("/") and name not in skip}
    for i in range(n_uavs):
        for rel in (UAV_ODOM, measurement_topic(multi_target), UAV_CMD_HEADING):
            topics[uav_topic(i, rel)] = TYPES[rel]
    return topics


def of_scenario(scenario) -> dict[str, str]:
    """Every topic of the graph that runs ``scenario``: the team's (``team_topics``) or the base's."""
    if scenario.team.decentralized:
        return team_topics(scenario.n_uavs)
    return all_topics(scenario.n_uavs, scenario.multi_target)
