"""Fill a ROS message from YAML values, as ``ros2 topic pub`` reads them.

``fill_message(msg, {"header": {"frame_id": "map"}, "vector": {"x": 1}})``: a mapping per
message, a list per array or sequence (of values or of mappings), scalars converted to the
field's type (an integer is accepted for a float field, an integral float for an integer
field; a bool only for a bool field; a number for a string field becomes its text, as in
Jazzy's ros2). ``header: auto`` (a std_msgs/Header) and ``stamp: now`` (a
builtin_interfaces/Time) are filled with the time of each publication: ``fill_message``
returns one setter per such field, to be called with a Time before each publish.
Anything else that does not fit raises ``FillError`` naming the field.
"""

from __future__ import annotations

from typing import Callable

from uavtrack_tools.ros.msgdefs import UnknownMessageType, message_class

#: each integer type's range (rclpy's setters do not check it; the serializer would wrap the value)
INTEGER_RANGES = {f"{sign}int{bits}": ((0, 2 ** bits - 1) if sign else (-2 ** (bits - 1), 2 ** (bits - 1) - 1))
                  for sign in ("", "u") for bits in (8, 16, 32, 64)}
INTEGER_TYPES = frozenset(INTEGER_RANGES)
FLOAT32_MAX = 3.4028234663852886e38
FLOAT_TYPES = frozenset({"float", "double"})
HEADER = "std_msgs/Header"
TIME = "builtin_interfaces/Time"


class FillError(ValueError):
    """A value that does not fit its field (the message names the field)."""


def parse_field_type(kind: str) -> tuple[str, bool, int | None, bool]:
    """A field type's (element type, is a list, size limit, the size is exact):
    ``'sequence<geometry_msgs/Point, 5>'`` -> ``('geometry_msgs/Point', True, 5, False)``,
    ``'double[36]'`` -> ``('double', True, 36, True)``, ``'string<=8'`` -> ``('string<=8', False, None, False)``."""
    if kind.startswith("sequence<") and kind.endswith(">"):
        element, _, bound = kind[len("sequence<"):-1].partition(",")
        return element.strip(), True, int(bound) if bound.strip() else None, False
    if kind.endswith("]") and "[" in kind:
        size = kind[kind.rindex("[") + 1:-1]
        element = kind[:kind.rindex("[")]
        if size.startswith("<="):
            return element, True, int(size[2:]), False
        return element, True, int(size), True
    return kind, False, None, False


def _base(kind: str) -> str:
    return kind.split("<=")[0]


def scalar(kind: str, value, where: str):
    """``value`` converted to the primitive field type ``kind`` (FillError if it does not fit)."""
    base = _base(kind)

    def wrong(expected: str):
        return FillError(f"field '{where}' is {kind}: expected {expected}, got {value!r}")

    if base == "boolean":
        if not isinstance(value, bool):
            raise wrong("true or false")
        return value
    if base in INTEGER_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
            raise wrong("an integer")
        low, high = INTEGER_RANGES[base]
        if not low <= int(value) <= high:
            raise wrong(f"an integer in {low}..{high}")
        return int(value)
    if base in FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise wrong("a number")
        if base == "float" and abs(value) > FLOAT32_MAX and abs(value) != float("inf"):
            raise wrong("a number within float32's range")
        return float(value)
    if base in ("string", "wstring"):
        if isinstance(value, (list, dict)) or value is None:
            raise wrong("a string")
        text = value if isinstance(value, str) else str(value)
        if "<=" in kind and len(text) > int(kind.split("<=")[1]):
            raise wrong(f"at most {kind.split('<=')[1]} characters")
        return text
    if base == "octet":
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
            raise wrong("an integer 0..255")
        return bytes([value])
    if base == "char":
        if isinstance(value, str) and len(value) == 1:
            return value
        raise wrong("one character")
    raise FillError(f"field '{where}' has type {kind}, which this tool cannot fill")


def _message_type(kind: str, where: str):
    try:
        return message_class(kind)
    except UnknownMessageType as error:
        raise FillError(f"field '{where}': {error}") from None


def _assign(message, name: str, value, where: str) -> None:
    try:
        setattr(message, name, value)
    except (AssertionError, TypeError, ValueError) as error:   # rclpy's setters check ranges and lengths
        raise FillError(f"field '{where}': {error}") from None


def fill_message(message, values, path: str = "") -> list[Callable]:
    """Set the fields of ``message`` named in the mapping ``values``; the time setters (see module doc)."""
    if not isinstance(values, dict):
        what = f"field '{path.rstrip('.')}'" if path else "the message"
        raise FillError(f"{what} needs a mapping of field names to values, not {values!r}")
    fields = message.get_fields_and_field_types()
    setters: list[Callable] = []
    for name, value in values.items():
        where = f"{path}{name}"
        if name not in fields:
            raise FillError(f"{type(message).__module__.split('.')[0]}/{type(message).__name__} has no field "
                            f"'{where}' (its fields: {', '.join(fields)})")
        kind = fields[name]
        element, is_list, size, exact = parse_field_type(kind)
        if is_list:
            if not isinstance(value, list):
                raise FillError(f"field '{where}' is {kind}: expected a list, got {value!r}")
            if size is not None and (len(value) != size if exact else len(value) > size):
                raise FillError(f"field '{where}' is {kind}: expected {'' if exact else 'at most '}{size} "
                                f"elements, got {len(value)}")
            if "/" in element:
                items = []
                for index, item in enumerate(value):
                    child = _message_type(element, where)()
                    setters += fill_message(child, item, f"{where}[{index}].")
                    items.append(child)
            else:
                items = [scalar(element, item, f"{where}[{index}]") for index, item in enumerate(value)]
            _assign(message, name, items, where)
        elif "/" in kind:
            child = getattr(message, name)
            if kind == HEADER and value == "auto":
                setters.append(lambda stamp, header=child: setattr(header, "stamp", stamp))
            elif kind == TIME and value == "now":
                setters.append(lambda stamp, owner=message, field=name: setattr(owner, field, stamp))
            else:
                setters += fill_message(child, value, f"{where}.")
        else:
            _assign(message, name, scalar(kind, value, where), where)
    return setters
