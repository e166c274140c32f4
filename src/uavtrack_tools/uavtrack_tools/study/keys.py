"""A study's grid keys and how each one changes a scenario: ``apply_keys(scenario, {key: value})``.

A key is one of:

* a dotted scenario parameter (``scenario.PARAMETER_SPECS``: ``measurement.delay_variance``), set through
  ``Scenario.with_parameters`` and validated there;
* a short alias of one: any dot-suffix of its name that no other parameter shares (``delay_variance``,
  ``turn_limit``, ``speed``); derived from ``PARAMETER_SPECS``, so a parameter added there has its alias;
* a special key of :data:`SPECIAL_KEYS`, a function ``(scenario, value) -> scenario`` for what is not one
  parameter (``uavs``: the team size, ``with_formation``; ``targets``: the number of targets, ``with_targets``).
  A new one is one line of that table.

Special keys apply first, in the table's order, then every parameter at once (one validation).
"""

from __future__ import annotations

from typing import Any, Callable

from uavtrack_core.scenario import (
    PARAMETER_SPECS,
    ROS_RESERVED_KEYS,
    Scenario,
    ScenarioError,
    with_formation,
    with_targets,
)

from .errors import StudyError


def _team_size(scenario: Scenario, value: Any) -> Scenario:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ScenarioError(f"'uavs' must be a positive integer (UAVs in the default formation), got {value!r}", "uavs")
    return with_formation(scenario, value)


def _target_count(scenario: Scenario, value: Any) -> Scenario:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ScenarioError(f"'targets' must be a positive integer (targets, the file's then the default spread), "
                            f"got {value!r}", "targets")
    return with_targets(scenario, value)


#: key -> (scenario, value) -> scenario, for the keys that are not one scenario parameter
SPECIAL_KEYS: dict[str, Callable[[Scenario, Any], Scenario]] = {
    "uavs": _team_size,
    "targets": _target_count,
}

#: parameters a study does not vary: each cell's seeds and steps come from the study itself
_NOT_VARIED = frozenset({"seed", "steps", "controller"}) | ROS_RESERVED_KEYS


def aliases() -> dict[str, str]:
    """Every unique dot-suffix of a parameter name -> that name (``turn_limit`` -> ``uav.turn_limit``)."""
    owners: dict[str, set] = {}
    for name in PARAMETER_SPECS:
        parts = name.split(".")
        for i in range(1, len(parts)):
            owners.setdefault(".".join(parts[i:]), set()).add(name)
    return {alias: next(iter(names)) for alias, names in owners.items()
            if len(names) == 1 and alias not in PARAMETER_SPECS and alias not in SPECIAL_KEYS}


def canonical_key(key: Any) -> str:
    """The special key or dotted parameter name that ``key`` stands for; ``StudyError`` if none."""
    if not isinstance(key, str):
        raise StudyError(f"key {key!r} is not a string", str(key))
    if key in SPECIAL_KEYS or (key in PARAMETER_SPECS and key not in _NOT_VARIED):
        return key
    found = aliases().get(key)
    if found is not None and found not in _NOT_VARIED:
        return found
    if key in _NOT_VARIED:
        raise StudyError(f"key '{key}' is not varied by a study: give the study's 'seeds', 'steps' or "
                        "'controllers' instead", key)
    raise StudyError(f"unknown key '{key}': not a scenario parameter (docs/scenario.md), a unique suffix of one, "
                    f"nor one of {', '.join(SPECIAL_KEYS)}", key)


def apply_keys(scenario: Scenario, values: dict) -> Scenario:
    """``scenario`` with every ``key: value`` applied (keys as given, aliases allowed); ``StudyError`` names the
    key of an unknown key or of a value the scenario refuses."""
    special, dotted = {}, {}
    for key, value in values.items():
        name = canonical_key(key)
        into = special if name in SPECIAL_KEYS else dotted
        if name in into:
            raise StudyError(f"keys '{into[name][0]}' and '{key}' both set '{name}'", key)
        into[name] = (key, value)
    for name in SPECIAL_KEYS:
        if name in special:
            key, value = special[name]
            try:
                scenario = SPECIAL_KEYS[name](scenario, value)
            except ScenarioError as exc:
                raise StudyError(f"key '{key}' = {value!r}: {exc}", key) from exc
    if dotted:
        try:
            scenario = scenario.with_parameters(**{name: value for name, (_, value) in dotted.items()})
        except ScenarioError as exc:
            if exc.key in dotted:
                given, value = dotted[exc.key]
                raise StudyError(f"key '{given}' = {value!r}: {exc}", given) from exc
            keys = ", ".join(f"'{k}'" for k, _ in dotted.values())
            raise StudyError(f"keys {keys} together: {exc}", exc.key) from exc
    return scenario
