"""Controller names: a built-in name, ``package.module:Class``, or an entry point of group ``uavtrack.controllers``.

``resolve_controller(name)`` returns a factory ``model -> controller`` or raises
``ControllerNameError`` saying what is wrong (unknown name, module not importable, no such
class, not callable), so that a bad name stops a run before anything starts. An entry point
named ``my-ctl`` in group ``uavtrack.controllers`` pointing at ``my_package.module:MyController``
makes ``--controller my-ctl`` work once the package is installed.
"""

from __future__ import annotations

import functools
import importlib

ENTRY_POINT_GROUP = "uavtrack.controllers"


class ControllerNameError(ValueError):
    """A controller name that does not resolve to a controller class."""


def builtin_names() -> tuple[str, ...]:
    from .controllers import CONTROLLER_NAMES
    from .receding import RECEDING_NAMES

    return CONTROLLER_NAMES + RECEDING_NAMES


def _entry_points():
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _builtin(name: str):
    from .controllers import CONTROLLER_NAMES, Controller
    from .receding import RECEDING_NAMES, RecedingHorizonController

    if name in CONTROLLER_NAMES:
        return functools.partial(Controller, name=name)
    if name in RECEDING_NAMES:
        return functools.partial(RecedingHorizonController, name=name)
    return None


def _load(module_name: str, attribute: str, what: str):
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:   # ImportError, or the module itself failing: either way the name is unusable
        raise ControllerNameError(f"controller {what}: cannot import module {module_name!r}: "
                                  f"{type(exc).__name__}: {exc}") from exc
    target = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ControllerNameError(f"controller {what}: module {module_name!r} has no attribute {attribute!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ControllerNameError(f"controller {what}: {module_name}:{attribute} is not a class or callable")
    return target


def resolve_controller(name: str):
    """The factory ``model -> controller`` of ``name``."""
    if not isinstance(name, str) or not name.strip():
        raise ControllerNameError(f"controller name must be a non-empty string, got {name!r}")
    found = _builtin(name)
    if found is not None:
        return found
    if ":" in name:
        module_name, _, attribute = name.partition(":")
        if not module_name or not attribute:
            raise ControllerNameError(f"controller {name!r}: expected 'package.module:Class'")
        return _load(module_name, attribute, repr(name))
    points = _entry_points()
    if name in points:
        value = points[name].value
        module_name, _, attribute = value.partition(":")
        return _load(module_name.strip(), attribute.strip() or "", f"{name!r} (entry point {value!r})")
    known = ", ".join(builtin_names() + tuple(sorted(points)))
    raise ControllerNameError(f"unknown controller {name!r}: not a built-in or an entry point of group "
                              f"{ENTRY_POINT_GROUP!r} (known: {known}), nor of the form 'package.module:Class'")
