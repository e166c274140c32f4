"""``uavtrack topic pub``: publish a message given as YAML, once, N times or at a rate, as ``ros2 topic pub``.

Prints ``publisher: beginning loop`` and ``publishing #N: <repr>`` as ros2 does. With ``--once`` or
``--times`` it first waits for a matching subscription (``-w`` sets how many), and before exiting
waits until every reliable subscriber has acknowledged what was sent (then ``--keep-alive``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import yaml

from uavtrack_tools.ros.session import CommandFailed, RosSession

_SLICE_S = 0.05


@dataclass
class PubOptions:
    rate: float = 1.0
    print_nth: int = 1
    times: int = 0                      # 0: until Ctrl-C
    wait_matching: int | None = None    # None: 1 with --once/--times, else 0
    max_wait_s: float | None = None
    keep_alive_s: float = 0.1
    qos_profile: str = "default"
    qos_depth: int | None = None
    qos_history: str | None = None
    qos_reliability: str | None = None
    qos_durability: str | None = None


def publish_qos(options: PubOptions):
    """The preset ``qos_profile`` with the ``qos_*`` overrides applied."""
    from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSPresetProfiles, QoSReliabilityPolicy

    profile = QoSPresetProfiles.get_from_short_key(options.qos_profile)
    if options.qos_history is not None:
        profile.history = QoSHistoryPolicy.get_from_short_key(options.qos_history)
    if options.qos_reliability is not None:
        profile.reliability = QoSReliabilityPolicy.get_from_short_key(options.qos_reliability)
    if options.qos_durability is not None:
        profile.durability = QoSDurabilityPolicy.get_from_short_key(options.qos_durability)
    if options.qos_depth is not None:
        profile.depth = options.qos_depth
    elif profile.history == QoSHistoryPolicy.KEEP_LAST and profile.depth == 0:
        profile.depth = 1
    return profile


def prepare_message(type_name: str, values_text: str):
    """(message, time setters) from the type name and the YAML values; CommandFailed naming what is wrong."""
    from uavtrack_tools.ros.message_values import FillError, fill_message
    from uavtrack_tools.ros.msgdefs import UnknownMessageType, message_class

    try:
        msg_class = message_class(type_name)
    except UnknownMessageType as error:
        raise CommandFailed(f"The passed message type is invalid: {error}") from None
    try:
        values = yaml.safe_load(values_text) if values_text.strip() else {}
    except yaml.YAMLError as error:
        raise CommandFailed(f"The passed value is not valid YAML: {error}") from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise CommandFailed("The passed value needs to be a dictionary in YAML format")
    message = msg_class()
    try:
        setters = fill_message(message, values)
    except FillError as error:
        raise CommandFailed(f"Failed to populate field: {error}") from None
    return msg_class, message, setters


def _wait_matching(session: RosSession, publisher, wanted: int, max_wait_s: float | None) -> None:
    start = time.monotonic()
    next_notice = start
    while publisher.get_subscription_count() < wanted:
        now = time.monotonic()
        if session.stopping:
            raise KeyboardInterrupt
        if max_wait_s is not None and now - start >= max_wait_s:
            raise CommandFailed(f"Timed out waiting for subscribers: Expected {wanted} subscribers but only got "
                                f"{publisher.get_subscription_count()} subscribers")
        if now >= next_notice:
            print(f"Waiting for at least {wanted} matching subscription(s)...", flush=True)
            next_notice += 1.0
        session.spin_once(0.1)


def publish(session: RosSession, topic: str, type_name: str, values_text: str, options: PubOptions) -> int:
    """Publish until ``options.times`` messages are out (0: until Ctrl-C); 0 on success."""
    from rclpy.duration import Duration
    from rclpy.qos import ReliabilityPolicy

    msg_class, message, setters = prepare_message(type_name, values_text)
    qos = publish_qos(options)
    wanted = options.wait_matching if options.wait_matching is not None else int(options.times != 0)
    if wanted == 0 and options.max_wait_s is not None:
        raise CommandFailed("--max-wait-time-secs option is only effective with "
                            "--wait-matching-subscriptions, --once or --times")
    node = session.node
    publisher = node.create_publisher(msg_class, topic, qos)
    _wait_matching(session, publisher, wanted, options.max_wait_s)
    print("publisher: beginning loop", flush=True)
    period = 1.0 / options.rate
    count = 0
    next_time = time.monotonic()
    while not session.stopping and (options.times == 0 or count < options.times):
        now_msg = node.get_clock().now().to_msg()
        for setter in setters:
            setter(now_msg)
        count += 1
        if options.print_nth and count % options.print_nth == 0:
            print(f"publishing #{count}: {message!r}\n", flush=True)
        publisher.publish(message)
        if options.times and count >= options.times:
            break
        next_time += period
        while not session.stopping and time.monotonic() < next_time:
            session.spin_once(min(_SLICE_S, max(0.0, next_time - time.monotonic())))
    if qos.reliability == ReliabilityPolicy.RELIABLE:   # what was sent reaches every matched subscriber
        deadline = time.monotonic() + 5.0
        while not session.stopping and time.monotonic() < deadline:
            if publisher.wait_for_all_acked(Duration(seconds=_SLICE_S)):
                break
    session.spin_for(options.keep_alive_s)
    return 0
