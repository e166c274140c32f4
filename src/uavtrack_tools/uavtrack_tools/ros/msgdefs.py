"""Message definitions from the installed interface packages, without rosidl_runtime_py.

``schema_text`` builds the ``ros2msg`` schema that rosbag2 stores in MCAP: the type's
``.msg`` text followed by every dependency, each introduced by a line of 80 ``=`` and
``MSG: pkg/Name``. ``message_class`` imports the Python class for ``pkg/msg/Name``.
"""

from __future__ import annotations

import importlib
import os
import sys
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
    # ROS 1 style aliases still accepted by rosidl
    "time", "duration",
})


class UnknownMessageType(LookupError):
    """The type name is malformed or its package is not installed here."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Name`` or ``pkg/Name`` -> ``(pkg, Name)``."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise UnknownMessageType(f"not a message type name: {type_name!r} (expected pkg/msg/Name)")


def full_type_name(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``."""
    package, name = split_type_name(type_name)
    return f"{package}/msg/{name}"


def message_class(type_name: str):
    """The rclpy message class for ``pkg/msg/Name`` (imported from ``pkg.msg``)."""
    package, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{package}.msg")
    except ImportError as error:
        raise UnknownMessageType(f"message package {package!r} of {type_name!r} is not installed") from error
    try:
        return getattr(module, name)
    except AttributeError:
        raise UnknownMessageType(f"package {package!r} has no message {name!r}") from None


def share_prefixes() -> list[Path]:
    """The install prefixes searched for definitions and the ament index: ``AMENT_PREFIX_PATH``, then
    ``sys.prefix`` (the PyPI wheels' prefix, which sets no AMENT_PREFIX_PATH)."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return prefixes


@lru_cache(maxsize=None)
def msg_file_text(package: str, name: str) -> str:
    """The text of ``share/<package>/msg/<name>.msg`` from AMENT_PREFIX_PATH or sys.prefix."""
    for prefix in share_prefixes():
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path.read_text()
    raise UnknownMessageType(
        f"no {package}/msg/{name}.msg under {', '.join(str(p) for p in share_prefixes())}/share")


def _base_type(field_type: str) -> str:
    base = field_type.split("[", 1)[0]
    return base.split("<=", 1)[0]


def field_dependencies(package: str, text: str) -> list[tuple[str, str]]:
    """The (package, Name) of every non-primitive field type named in a ``.msg`` text."""
    dependencies = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        base = _base_type(line.split()[0])
        if base in PRIMITIVE_TYPES:
            continue
        if "/" in base:
            dep = split_type_name(base)
        elif base == "Header":
            dep = ("std_msgs", "Header")
        else:
            dep = (package, base)
        if dep not in dependencies:
            dependencies.append(dep)
    return dependencies


@lru_cache(maxsize=None)
def schema_text(type_name: str) -> str:
    """The ros2msg schema of ``type_name``: its .msg text plus all dependencies, depth first."""
    package, name = split_type_name(type_name)
    root = msg_file_text(package, name)
    ordered: list[tuple[str, str]] = []

    def visit(pkg: str, text: str) -> None:
        for dep in field_dependencies(pkg, text):
            if dep in ordered or dep == (package, name):
                continue
            ordered.append(dep)
            visit(dep[0], msg_file_text(*dep))

    visit(package, root)
    parts = [root.rstrip("\n")]
    for dep_package, dep_name in ordered:
        parts.append(f"{SEPARATOR}\nMSG: {dep_package}/{dep_name}\n{msg_file_text(dep_package, dep_name).rstrip(chr(10))}")
    return "\n".join(parts) + "\n"
