"""``uavtrack topic echo``: messages as YAML, field by field, like ``ros2 topic echo``."""

from __future__ import annotations

import array
from collections import OrderedDict

import yaml

from uavtrack_tools.ros.graph import wait_for_topic
from uavtrack_tools.ros.session import CommandFailed, RosSession


def message_to_ordered_dict(message) -> OrderedDict:
    """Every field of a ROS message, nested messages and sequences converted recursively."""
    return OrderedDict((name, _convert(getattr(message, name))) for name in message.get_fields_and_field_types())


def _convert(value):
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_ordered_dict(value)
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, array.array) or hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_convert(v) for v in value]
    return value


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(OrderedDict, lambda dumper, data: dumper.represent_dict(data.items()))


def to_yaml(value) -> str:
    """Block-style YAML of a converted message or field value."""
    return yaml.dump(value, Dumper=_Dumper, default_flow_style=False, allow_unicode=True, width=10_000)


def select_field(message, path: str | None):
    """``message`` itself, or the field at dotted ``path`` (CommandFailed if absent)."""
    value = message
    if path:
        for part in path.split("."):
            if not hasattr(value, "get_fields_and_field_types") or part not in value.get_fields_and_field_types():
                raise CommandFailed(f"field '{path}' does not exist in {type(message).__name__} (no '{part}')")
            value = getattr(value, part)
    return _convert(value)


def format_message(message, field: str | None = None) -> str:
    value = select_field(message, field)
    text = to_yaml(value)
    if not isinstance(value, (dict, list)) and text.endswith("\n...\n"):
        text = text[: -len("...\n")]
    return text + "---"


def echo(session: RosSession, topic: str, type_name: str | None, once: bool, field: str | None,
         timeout: float | None, discovery_timeout: float = 5.0) -> int:
    """Print messages of ``topic`` until Ctrl-C (or one with ``once``); 1 if none within ``timeout``."""
    from uavtrack_tools.ros.msgdefs import UnknownMessageType, message_class
    from uavtrack_tools.ros.qos import adapted_subscription_qos

    node = session.node
    if type_name is None:
        types = wait_for_topic(session, topic, timeout if timeout is not None else discovery_timeout,
                               need_publisher=True)
        if len(types) != 1:
            raise CommandFailed(f"topic '{topic}' has several types {types}; give the type as an argument")
        type_name = types[0]
    try:
        msg_type = message_class(type_name)
    except UnknownMessageType as error:
        raise CommandFailed(str(error)) from None
    if field:
        select_field(msg_type(), field)
    qos = adapted_subscription_qos([p.qos_profile for p in node.get_publishers_info_by_topic(topic)], depth=100)
    received = []

    def on_message(message):
        if once and received:
            return
        received.append(True)
        print(format_message(message, field), flush=True)

    node.create_subscription(msg_type, topic, on_message, qos)
    if not session.spin_until(lambda: bool(received), timeout):
        if session.stopping:
            return 0
        raise CommandFailed(f"no message on '{topic}' within {timeout:g} s")
    if not once:
        session.spin_until(lambda: False, None)
    return 0
