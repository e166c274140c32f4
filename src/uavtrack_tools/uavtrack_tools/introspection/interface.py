"""``uavtrack interface list|packages|package|show|proto``: the installed interface definitions, as ``ros2 interface``.

``show`` prints a definition file line by line and, under each field of a message type, that type's
definition one tab deeper (recursively). Which line is a comment follows rosidl_adapter's reading of the
line on its own, quirks included, so the output is ros2's byte for byte: a line starting with ``#`` is a
comment unless nothing is left of it once the ``#`` characters and a lone ``[unit]`` are taken off; an
indented ``# ...`` line is not one; a field's or constant's trailing comment is cut off at the first
place its text occurs in the line, less one character (so ``x # note`` keeps ``x #``). The top level keeps
its comments and blank lines unless ``--no-comments``; nested definitions show none unless
``--all-comments``. ``proto`` prints the YAML of a default message (a service's request, an action's
goal) as rosidl_runtime_py's ``message_to_yaml`` writes it, in double quotes unless ``--no-quotes``.
"""

from __future__ import annotations

import array
import re
import sys
import textwrap
from collections import OrderedDict
from dataclasses import dataclass
from typing import Iterator

import numpy
import yaml

from uavtrack_tools.ros.interfaces import interface_class, interface_path, interfaces, resources
from uavtrack_tools.ros.msgdefs import PRIMITIVE_TYPES

#: ``ros2 interface list``'s sections: title and interface kind
SECTIONS = (("Messages:", "msg"), ("Services:", "srv"), ("Actions:", "action"))

#: a unit in brackets, which rosidl_adapter takes out of a comment when it is the only one
_UNIT = re.compile(r"(\s*\[([^,\]]+)\])")
SEPARATOR = "---"


@dataclass(frozen=True)
class DefinitionLine:
    """One line of a definition file as ``ros2 interface show`` reads it."""

    text: str                    # the line, right-stripped
    comment: bool = False        # a comment line, left out without comments
    trailing: str | None = None  # a field's or constant's trailing comment (as rosidl_adapter keeps it)
    nested: str | None = None    # ``pkg/msg/Name`` of a field of message type

    def shown(self, comments: bool) -> str | None:
        """The text printed for this line (None: nothing)."""
        if comments:
            return self.text
        if not self.text or self.comment:
            return None
        if self.trailing is not None:
            return self.text[:self.text.find(self.trailing) - 1].strip()
        return self.text


def _kept_comment(text: str) -> str | None:
    """A one-line comment as rosidl_adapter keeps it: a lone ``[unit]`` removed, then dedented; None when
    nothing is left."""
    matches = _UNIT.findall(text)
    if len(matches) == 1:
        text = text.replace(matches[0][0], "")
    return textwrap.dedent(text) if text else None


def _nested_type(package: str, type_string: str) -> str | None:
    base = type_string[:type_string.rindex("[")] if type_string.endswith("]") and "[" in type_string else type_string
    if base in PRIMITIVE_TYPES or base.split("<=")[0] in ("string", "wstring"):
        return None
    owner, _, name = base.rpartition("/")
    return f"{owner or package}/msg/{name}"


def classify(package: str, text: str) -> DefinitionLine:
    """Read one right-stripped line of ``package``'s definition file (tabs count as spaces)."""
    spaced = text.replace("\t", " ")
    if text == SEPARATOR or not spaced:
        return DefinitionLine(text)
    if spaced.startswith("#"):
        return DefinitionLine(text, comment=_kept_comment(spaced.lstrip("#")) is not None)
    body, hash_at, comment = spaced.partition("#")
    if hash_at and not body.strip():
        return DefinitionLine(text)                        # an indented comment: belongs to nothing
    type_string, _, rest = body.rstrip().partition(" ")
    if not rest.lstrip():
        return DefinitionLine(text)
    trailing = _kept_comment(comment.lstrip("#")) if hash_at else None
    nested = None if "=" in rest else _nested_type(package, type_string)
    return DefinitionLine(text, trailing=trailing, nested=nested)


def show_lines(identifier: str, comments: bool = True, nested_comments: bool = False,
               depth: int = 0) -> Iterator[str]:
    """The lines ``ros2 interface show IDENTIFIER`` prints, as they are read (ValueError, LookupError)."""
    parts = identifier.split("/")
    if len(parts) != 3:
        raise ValueError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    with open(interface_path(identifier)) as definition:
        for raw in definition:
            line = classify(parts[0], raw.rstrip())
            text = line.shown(comments)
            if text is not None:
                yield "\t" * depth + text if text else ""
            if line.nested:
                yield from show_lines(line.nested, nested_comments, nested_comments, depth + 1)


def list_lines(kinds: tuple[str, ...] = ("msg", "srv", "action")) -> list[str]:
    """``ros2 interface list``: each wanted section's title and its ``    pkg/kind/Name`` lines."""
    lines = []
    for title, kind in SECTIONS:
        if kind in kinds:
            lines.append(title)
            found = interfaces(kind=kind)
            lines += [f"    {package}/{name}" for package in sorted(found) for name in found[package]]
    return lines


def package_lines(package: str, kinds: tuple[str, ...] = ()) -> list[str]:
    """``ros2 interface package PKG``: its interfaces, of the given kinds (none given: all); LookupError."""
    if not kinds:
        return [f"{package}/{name}" for name in interfaces([package]).get(package, [])]
    return [f"{package}/{name}" for kind in kinds for name in interfaces([package], kind).get(package, [])]


def packages_lines(kind: str | None = None) -> list[str]:
    """``ros2 interface packages``: the packages with interfaces (of ``kind``), sorted."""
    return sorted(interfaces(kind=kind) if kind else resources("rosidl_interfaces"))


def _plain(value):
    """A field value as rosidl_runtime_py's ``message_to_ordereddict`` converts it."""
    if isinstance(value, bytes):
        return "".join(chr(c) for c in value)
    if isinstance(value, numpy.number):          # before float: numpy.float64 is one
        return value.item()
    if isinstance(value, (str, bool, int, float)):
        return value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        return [_plain(v) for v in value]
    return OrderedDict((name, _plain(getattr(value, name))) for name in value.get_fields_and_field_types())


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(OrderedDict, lambda dumper, data: yaml.nodes.MappingNode(
    "tag:yaml.org,2002:map", [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()]))


def prototype(identifier: str, quotes: bool = True) -> str:
    """``ros2 interface proto``'s text: the YAML of a default message (request, goal)."""
    interface = interface_class(identifier)
    if all(hasattr(interface, part) for part in ("Goal", "Result", "Feedback")):
        instance = interface.Goal()
    elif hasattr(interface, "Request") and hasattr(interface, "Response"):
        instance = interface.Request()
    else:
        instance = interface()
    text = yaml.dump(_plain(instance), Dumper=_Dumper, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=False)
    return f'"{text}"' if quotes else text
