"""The interface packages installed here, found through the ament index as ``rosidl_runtime_py`` finds them.

A prefix (``AMENT_PREFIX_PATH``, then ``sys.prefix``: ``msgdefs.share_prefixes``) holds
``share/ament_index/resource_index/<type>/<name>``; the first prefix that has a resource wins. A package
exists when it has a ``packages`` resource; its ``rosidl_interfaces`` resource lists its definition files
(``msg/Name.msg``, ``msg/Name.idl``, ``srv/...``, ``action/...``), one a line. Names with ``_`` are hidden
(generated ones such as ``srv/Name_Event``). Lookup failures raise ``LookupError`` and malformed names
``ValueError`` with rosidl_runtime_py's messages, which ros2cli prints.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from uavtrack_tools.ros.msgdefs import share_prefixes

INDEX = Path("share") / "ament_index" / "resource_index"

#: an interface kind, the folder of its files and the suffixes its files take there
KINDS = {"msg": (".msg", ".idl"), "srv": (".srv", ".idl"), "action": (".action", ".idl")}


def resources(resource_type: str) -> dict[str, Path]:
    """Every resource name of ``resource_type`` and the first prefix that has it."""
    found: dict[str, Path] = {}
    for prefix in share_prefixes():
        folder = prefix / INDEX / resource_type
        if folder.is_dir():
            for entry in sorted(os.listdir(folder)):
                if not entry.startswith("."):
                    found.setdefault(entry, prefix)
    return found


def package_prefix(package: str) -> Path | None:
    """The prefix of ``package`` (None when no prefix has it)."""
    for prefix in share_prefixes():
        if (prefix / INDEX / "packages" / package).is_file():
            return prefix
    return None


def _definition_files(package: str) -> list[str] | None:
    """The lines of the package's ``rosidl_interfaces`` resource (None: it has none)."""
    for prefix in share_prefixes():
        path = prefix / INDEX / "rosidl_interfaces" / package
        if path.is_file():
            return path.read_text().splitlines()
    return None


def interfaces(packages: list[str] | None = None, kind: str | None = None) -> dict[str, list[str]]:
    """``{package: sorted ['msg/Name', ...]}`` of ``packages`` (default: every interface package), of one
    ``kind`` (msg, srv, action) or all; packages without such interfaces are left out. An unknown package
    raises ``LookupError("Unknown package 'P'")``."""
    names = packages if packages else list(resources("rosidl_interfaces"))
    found = {}
    for package in names:
        if package_prefix(package) is None:
            raise LookupError(f"Unknown package '{package}'")
        files = _definition_files(package)
        if files is None:
            continue
        chosen = set()
        for entry in files:
            folder, _, rest = entry.partition("/")
            stem, _, suffix = rest.rpartition(".")
            if "_" in entry or not stem or (kind is not None and folder != kind):
                continue
            if kind is None or f".{suffix}" in KINDS[kind]:
                chosen.add(f"{folder}/{stem}")
        if chosen:
            found[package] = sorted(chosen)
    return found


def interface_path(identifier: str) -> Path:
    """The definition file of ``pkg/kind/Name`` (``.kind`` first, then ``.idl``), as ``get_interface_path``."""
    parts = identifier.split("/")
    if len(parts) < 2:
        raise ValueError(f"Invalid name '{identifier}'. Expected at least two parts separated by '/'")
    if not all(parts):
        raise ValueError(f"Invalid name '{identifier}'. Must not contain empty parts")
    if ".." in parts:
        raise ValueError(f"Invalid name '{identifier}'. Must not contain '..'")
    prefix = package_prefix(parts[0])
    if prefix is None:
        raise LookupError(f"Unknown package '{parts[0]}'")
    path = str(prefix / "share" / identifier)
    if "." not in parts[-1]:
        if os.path.exists(f"{path}.{parts[-2]}"):
            return Path(f"{path}.{parts[-2]}")
        path += ".idl"
    if not os.path.exists(path):
        raise LookupError(f"Could not find the interface '{path}'")
    return Path(path)


def interface_class(identifier: str):
    """The Python class of ``pkg/kind/Name`` (a message, or a service's or action's container), from its
    type support; ``LookupError`` naming what is missing."""
    parts = identifier.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    interface_path(identifier)            # the package's and the definition's messages first
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise LookupError(f"No Python type support for '{identifier}'") from None
