"""Controller names: a built-in name, ``package.module:Class``, or an entry point of group ``uavtrack.controllers``.

This module owns the construction of controllers: ``make_controller(name, scenario)`` is what the
Tracker and the Monte-Carlo engine call. ``resolve_controller(name)`` returns a factory
``model -> controller`` or raises ``ControllerNameError`` saying what is wrong (unknown name,
module not importable, no such class, not callable), so that a bad name stops a run before
anything starts. An entry point named ``my-ctl`` in group ``uavtrack.controllers`` pointing at
``my_package.module:MyController`` makes ``--controller my-ctl`` work once the package is installed.
"""

from __future__ import annotations

import functools
import importlib

from .controller_api import GuardedController, model_of
from .controllers import Controller
from .receding import RecedingHorizonController

ENTRY_POINT_GROUP = "uavtrack.controllers"

#: The built-in controllers and the class that implements each (built as ``cls(model, name=name)``).
_BUILTIN_CLASSES = {
    "none": Controller,
    "osa": Controller,
    "mem": Controller,
    "osa-global": Controller,
    "mem-global": Controller,
    "osa-rh": RecedingHorizonController,
}

#: The names of the built-in controllers, in the order help texts list them.
BUILTIN_CONTROLLERS: tuple[str, ...] = tuple(_BUILTIN_CLASSES)

#: The paper's five (no control, and the gradient and global searches of osa and mem): the built-in
#: controllers that ``controllers.Controller`` implements; ``osa-rh`` is this project's addition.
PAPER_CONTROLLERS: tuple[str, ...] = tuple(name for name, cls in _BUILTIN_CLASSES.items() if cls is Controller)


#: The controllers of a run with many targets (``uavtrack_core.multitarget.team``): none; osa and mem summed over
#: the tracks (tentative ones weighted); nearest, the baseline that gives each UAV to its nearest track.
TEAM_CONTROLLERS: tuple[str, ...] = ("none", "osa", "mem", "nearest")


class ControllerNameError(ValueError):
    """A controller name that does not resolve to a controller class."""


def _entry_points():
    from importlib.metadata import entry_points  # only for a name that is not built-in: ~45 ms to import

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _builtin(name: str):
    cls = _BUILTIN_CLASSES.get(name)
    return None if cls is None else functools.partial(cls, name=name)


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
    known = ", ".join(BUILTIN_CONTROLLERS + tuple(sorted(points)))
    raise ControllerNameError(f"unknown controller {name!r}: not a built-in or an entry point of group "
                              f"{ENTRY_POINT_GROUP!r} (known: {known}), nor of the form 'package.module:Class'")


def make_controller(name: str, scenario) -> GuardedController:
    """The controller ``name`` (built-in, ``module:Class`` or entry point) for a Scenario, guarded."""
    model = model_of(scenario)
    return GuardedController(name, resolve_controller(name)(model), model)
