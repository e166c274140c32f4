"""A study's spec file: what to fly, read and checked before anything starts.

The spec is YAML (docs/study.md)::

    scenario: my_scenario.yaml      # a params file, relative to the spec (default: the built-in paper scenario)
    controllers: [none, osa, mem]   # built-in names, package.module:Class or entry points
    seeds: 100                      # 0..99, or a list of seeds
    steps: 900                      # default: the scenario's
    chunk: auto                     # seeds per task (auto: see tasks.auto_chunk)
    parameters: {speed: 12.0}       # overrides of every cell (keys as the grid's)
    grid: {uavs: [2, 4], delay_variance: [50.0, 100.0]}   # every combination is a point of the grid
    shadows: {osa: osa-global}      # optional: a controller evaluated at every state of another's runs
    shadow_seeds: 10                # ... on the first this many seeds

``load_spec`` returns a :class:`Spec` with every point's scenario built (``keys.apply_keys``), so an
unknown key, an unknown controller or a value out of range is refused here, naming it (``StudyError``).
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from uavtrack_core.controller_registry import TEAM_CONTROLLERS, ControllerNameError, resolve_controller
from uavtrack_core.scenario import DECENTRALIZED_CONTROLLERS, Scenario, ScenarioError, load_scenario

from .errors import StudyError
from .keys import apply_keys

SPEC_KEYS = ("scenario", "controllers", "seeds", "steps", "chunk", "parameters", "grid", "shadows", "shadow_seeds")


@dataclass(frozen=True)
class Point:
    """One point of the grid: its index, the grid's values there (keys as the spec gives them) and its scenario."""

    index: int
    values: dict
    scenario: Scenario


@dataclass
class Spec:
    """A checked study: the points of its grid, the controllers flown at each, the seeds and steps."""

    scenario_file: str | None
    controllers: tuple
    seeds: tuple
    steps: int
    chunk: int | None                 # None: auto
    parameters: dict
    grid: dict                        # key -> list of values, in the spec's order
    points: list = field(default_factory=list)
    shadows: dict = field(default_factory=dict)
    shadow_seeds: tuple = ()

    @property
    def multi_target(self) -> bool:
        """Some point has many targets (its rows carry the multi-target figures)."""
        return any(p.scenario.multi_target for p in self.points)

    def document(self) -> dict:
        """What defines the study's results (``study.json``; ``--resume`` refuses a study that differs): the spec's
        fields and every point's full scenario parameters."""
        return {
            "scenario": self.scenario_file, "controllers": list(self.controllers), "seeds": list(self.seeds),
            "steps": self.steps, "chunk": self.chunk, "parameters": self.parameters,
            "grid": {k: list(v) for k, v in self.grid.items()}, "shadows": dict(self.shadows),
            "shadow_seeds": list(self.shadow_seeds),
            "points": [{"index": p.index, "values": p.values, "scenario": p.scenario.parameters} for p in self.points],
        }


def read_spec_file(path: str | os.PathLike) -> dict:
    """The spec's mapping; a file that cannot be read or is not a YAML mapping is a ``StudyError`` naming it."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise StudyError(f"cannot read spec {path}: {exc.strerror or exc}", str(path)) from exc
    except yaml.YAMLError as exc:
        raise StudyError(f"spec {path} is not valid YAML: {exc}", str(path)) from exc
    if not isinstance(document, dict):
        raise StudyError(f"spec {path}: expected a mapping of {', '.join(SPEC_KEYS)}", str(path))
    return document


def load_spec(path: str | os.PathLike) -> Spec:
    """Read and check the spec at ``path`` (a relative scenario path is taken from the spec's directory)."""
    return spec_from_document(read_spec_file(path), base=Path(path).parent)


def spec_from_document(document: dict, base: Path | None = None) -> Spec:
    """Check a spec mapping and expand its grid; ``StudyError`` names the first bad key or value."""
    unknown = [k for k in document if k not in SPEC_KEYS]
    if unknown:
        raise StudyError(f"unknown spec key '{unknown[0]}' (known: {', '.join(SPEC_KEYS)})", str(unknown[0]))
    scenario_file = document.get("scenario")
    if scenario_file is not None:
        if not isinstance(scenario_file, str):
            raise StudyError(f"'scenario' must be a file name, got {scenario_file!r}", "scenario")
        scenario_file = str((base or Path.cwd()) / scenario_file) if not os.path.isabs(scenario_file) else scenario_file
    try:
        base_scenario = load_scenario(scenario_file)
    except ScenarioError as exc:
        raise StudyError(f"'scenario': {exc}", exc.key or "scenario") from exc
    controllers = _controllers(document.get("controllers"))
    seeds = _seeds(document.get("seeds"))
    steps = _positive(document.get("steps", base_scenario.steps), "steps")
    chunk = document.get("chunk", "auto")
    chunk = None if chunk == "auto" else _positive(chunk, "chunk")
    parameters = _mapping(document.get("parameters", {}), "parameters")
    grid = _grid(document)
    shadows = _shadows(document.get("shadows", {}), controllers)
    shadow_count = _count(document.get("shadow_seeds", len(seeds) if shadows else 0), "shadow_seeds")
    spec = Spec(scenario_file, controllers, seeds, steps, chunk, parameters, grid, shadows=shadows,
                shadow_seeds=seeds[:shadow_count] if shadows else ())
    fixed = apply_keys(base_scenario, parameters) if parameters else base_scenario
    names = list(grid)
    for index, combination in enumerate(itertools.product(*(grid[k] for k in names))):
        values = dict(zip(names, combination))
        spec.points.append(Point(index, values, apply_keys(fixed, values)))
    _check_controllers(spec)
    return spec


def _check_controllers(spec: Spec) -> None:
    """A point with many targets flies the team controllers only (and no shadows); ``nearest`` needs many; a
    decentralized team flies ``scenario.DECENTRALIZED_CONTROLLERS`` (and no shadows)."""
    for point in spec.points:
        if point.scenario.team.decentralized:
            wrong = [c for c in spec.controllers if c not in DECENTRALIZED_CONTROLLERS]
            if wrong or spec.shadows:
                what = f"'{wrong[0]}' cannot fly" if wrong else "shadows are for a base station's team, not"
                raise StudyError(f"'{'controllers' if wrong else 'shadows'}': {what} point {point.index} "
                                 f"({_point_text(point)}), a decentralized team: its controllers are "
                                 f"{', '.join(DECENTRALIZED_CONTROLLERS)}", wrong[0] if wrong else "shadows")
        elif point.scenario.multi_target:
            wrong = [c for c in spec.controllers if c not in TEAM_CONTROLLERS]
            if wrong:
                raise StudyError(f"'controllers': '{wrong[0]}' cannot fly point {point.index} "
                                 f"({_point_text(point)}), which has many targets, missed echoes or clutter: "
                                 f"its controllers are {', '.join(TEAM_CONTROLLERS)}", wrong[0])
            if spec.shadows:
                raise StudyError(f"'shadows': point {point.index} ({_point_text(point)}) has many targets; "
                                 "shadows are for one target", "shadows")
        elif "nearest" in spec.controllers:
            raise StudyError(f"'controllers': 'nearest' gives each UAV its nearest track, and point {point.index} "
                             f"({_point_text(point)}) has one target", "nearest")


def _point_text(point: Point) -> str:
    return ", ".join(f"{k} = {v}" for k, v in point.values.items()) or "the scenario as given"


def _positive(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise StudyError(f"'{key}' must be a positive integer, got {value!r}", key)
    return int(value)


def _count(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise StudyError(f"'{key}' must be a non-negative integer, got {value!r}", key)
    return int(value)


def _mapping(value: Any, key: str) -> dict:
    if not isinstance(value, dict):
        raise StudyError(f"'{key}' must be a mapping of keys to values, got {value!r}", key)
    return dict(value)


def _controllers(value: Any) -> tuple:
    """The controllers, each resolved (an unknown one is refused by name); at least one, none twice."""
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise StudyError(f"'controllers' must list at least one controller, got {value!r}", "controllers")
    for name in value:
        if name in TEAM_CONTROLLERS:
            continue                 # checked against the kind of run of every point (``_check_controllers``)
        try:
            resolve_controller(name)
        except ControllerNameError as exc:
            raise StudyError(f"'controllers': {exc}", str(name)) from exc
    if len(set(value)) != len(value):
        raise StudyError(f"'controllers' names a controller twice: {value}", "controllers")
    return tuple(value)


def _seeds(value: Any) -> tuple:
    """``N`` (seeds 0..N-1) or a list of distinct non-negative seeds."""
    if isinstance(value, int) and not isinstance(value, bool):
        return tuple(range(_positive(value, "seeds")))
    if isinstance(value, list) and value:
        seeds = tuple(_count(s, "seeds") for s in value)
        if len(set(seeds)) != len(seeds):
            raise StudyError(f"'seeds' lists a seed twice: {value}", "seeds")
        return seeds
    raise StudyError(f"'seeds' must be a positive count or a list of seeds, got {value!r}", "seeds")


def _grid(document: dict) -> dict:
    """The grid's axes, each a non-empty list; no 'grid' key is one point (the scenario as given)."""
    if "grid" not in document:
        return {}
    grid = document["grid"]
    if not isinstance(grid, dict) or not grid:
        raise StudyError("the grid is empty: give each key a list of at least one value, or leave 'grid' out "
                         "to fly the scenario alone", "grid")
    out = {}
    for key, values in grid.items():
        values = values if isinstance(values, list) else [values]
        if not values:
            raise StudyError(f"grid key '{key}' has no values: the grid is empty", str(key))
        out[key] = values
    overlap = [k for k in out if k in document.get("parameters", {})]
    if overlap:
        raise StudyError(f"key '{overlap[0]}' is both in 'parameters' and in the grid", str(overlap[0]))
    return out


def _shadows(value: Any, controllers: tuple) -> dict:
    shadows = _mapping(value, "shadows")
    for flown, shadow in shadows.items():
        if flown not in controllers:
            raise StudyError(f"'shadows': '{flown}' is not one of the study's controllers", str(flown))
        try:
            resolve_controller(shadow)
        except ControllerNameError as exc:
            raise StudyError(f"'shadows': {exc}", str(shadow)) from exc
    return shadows
