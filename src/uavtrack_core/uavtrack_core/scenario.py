"""The scenario: one ROS 2 params file holds every default; this module reads and validates it.

The file has the ROS 2 params-file shape ``{"/**": {"ros__parameters": {...}}}``;
nested keys flatten with dots (``uav.speed``), exactly as rclpy names them, so the
nodes and the offline simulation read the same file and the same names.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .controller_registry import BUILTIN_CONTROLLERS, TEAM_CONTROLLERS, ControllerNameError, resolve_controller
from .files import write_atomic
from .target import transition_matrix

DEFAULT_SCENARIO_FILE = Path(str(resources.files("uavtrack_core") / "data" / "paper_scenario.yaml"))
MODES = ("lockstep", "realtime")
#: Keys ROS itself accepts in any node's parameters; the core ignores them.
ROS_RESERVED_KEYS = frozenset({"use_sim_time", "start_type_description_service"})


class ScenarioError(ValueError):
    """A scenario parameter is missing, unknown, of the wrong type or out of range."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class ParamSpec:
    """Type, range and meaning of one parameter; nodes turn it into a ParameterDescriptor."""

    name: str
    kind: str  # "double" | "integer" | "string" | "bool" | "double_array" | "integer_array"
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # True: the bound itself is not allowed
    high_open: bool = False
    choices: tuple[str, ...] = ()
    length: int | str | None = None  # for arrays: an int, "uavs" (one per UAV), "targets" (one per target),
                                     # "states" (4 per target: defines M), "shared_or_targets" (4, or 4 per target)

    def allowed(self) -> str:
        """Human-readable statement of the allowed values."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        parts = []
        if self.low is not None or self.high is not None:
            lo = "(" if self.low_open else "["
            hi = ")" if self.high_open else "]"
            low = "-inf" if self.low is None else f"{self.low:g}"
            high = "inf" if self.high is None else f"{self.high:g}"
            parts.append(f"in {lo}{low}, {high}{hi}")
        if self.length in _LENGTH_WORDS:
            parts.append(_LENGTH_WORDS[self.length])
        elif isinstance(self.length, int):
            parts.append(f"{self.length} entries")
        return (self.kind + " " + ", ".join(parts)).strip()

    def check_number(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            return False
        return True


_LENGTH_WORDS = {"uavs": "one entry per UAV", "targets": "one entry per target",
                 "states": "4 entries (x, y, vx, vy) per target, at least one target",
                 "shared_or_targets": "4 entries (shared by every target) or 4 per target"}
ASSOCIATIONS = ("gnn", "jpda")
ARCHITECTURES = ("centralized", "decentralized")
LINKS = ("full", "ring", "range")
#: Controllers the decentralized team flies by best response (each UAV's own objective, one heading each)
DECENTRALIZED_CONTROLLERS = ("none", "osa", "mem")
INITIATIONS = ("prior", "echoes")

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("dt", "double", "step length [s]", 0.0, None, low_open=True),
    ParamSpec("steps", "integer", "steps per run", 1, None),
    ParamSpec("seed", "integer", "seed from which every random stream is spawned", 0, 2**63 - 1),
    ParamSpec("controller", "string", f"heading controller: {', '.join(BUILTIN_CONTROLLERS)}, "
              "package.module:Class, or an entry point name of group uavtrack.controllers"),
    ParamSpec("target.initial_state", "double_array", "each target's x, y [m], vx, vy [m/s] at step 0, "
              "target after target", length="states"),
    ParamSpec("target.process_noise_diag", "double_array", "diagonal of Q (truth and filter): one for every "
              "target, or one per target", 0.0, None, length="shared_or_targets"),
    ParamSpec("target.appear_step", "integer_array", "step at which each target appears (0: from the start)",
              0, None, length="targets"),
    ParamSpec("target.disappear_step", "integer_array", "step after which each target is gone (-1: never)",
              -1, None, length="targets"),
    ParamSpec("measurement.detection_probability", "double", "probability that a target's echo reaches a UAV "
              "in a step", 0.0, 1.0, low_open=True),
    ParamSpec("measurement.clutter_rate", "double", "mean false echoes per UAV per step (Poisson), uniform "
              "over the clutter window", 0.0, 1e6),
    ParamSpec("measurement.clutter_delay_window", "double_array", "delay window [low, high] of the false "
              "echoes [m]", 0.0, None, length=2),
    ParamSpec("measurement.clutter_doppler_window", "double_array", "Doppler window [low, high] of the false "
              "echoes [m/s]", length=2),
    ParamSpec("tracker.association", "string", "echo-to-track association: gnn (global nearest neighbour, "
              "every UAV's echoes of a step jointly) or jpda (joint probabilistic, UAV after UAV)",
              choices=ASSOCIATIONS),
    ParamSpec("tracker.initiation", "string", "how tracks start: prior (each target's initial estimate is "
              "given) or echoes (born from the echoes of several UAVs, confirmed M of N)", choices=INITIATIONS),
    ParamSpec("tracker.gate_probability", "double", "chi-square (2 dof) gate of an echo for a track, per UAV",
              0.0, 1.0, low_open=True, high_open=True),
    ParamSpec("tracker.confirm_hits", "integer", "a tentative track is confirmed after this many steps with "
              "echoes (M of N) ...", 1, 1000),
    ParamSpec("tracker.confirm_window", "integer", "... within its last this many steps (N)", 1, 1000),
    ParamSpec("tracker.delete_misses", "integer", "a track is deleted after this many steps in a row without "
              "an echo", 1, 100000),
    ParamSpec("tracker.birth_uavs", "integer", "echoes: UAVs whose echoes must agree to start a track "
              "(at most N)", 2, 1000),
    ParamSpec("tracker.tentative_weight", "double", "weight of a tentative track in the team controller's "
              "objective (a confirmed track weighs 1)", 0.0, 1.0),
    ParamSpec("metrics.ospa_cutoff", "double", "OSPA/GOSPA cut-off c [m]", 0.0, None, low_open=True),
    ParamSpec("metrics.ospa_order", "double", "OSPA/GOSPA order p", 1.0, None),
    ParamSpec("filter.initial_covariance_diag", "double_array", "diagonal of P0", 0.0, None, low_open=True, length=4),
    ParamSpec("uav.speed", "double", "UAV speed V [m/s]", 0.0, None, low_open=True),
    ParamSpec("uav.turn_limit", "double", "turn limit C [rad per step]", 0.0, math.pi, low_open=True),
    ParamSpec("uav.initial_x", "double_array", "UAV x at step 0 [m]", length="uavs"),
    ParamSpec("uav.initial_y", "double_array", "UAV y at step 0 [m]", length="uavs"),
    ParamSpec("uav.initial_heading", "double_array", "UAV heading at step 0 [rad, REP-103 yaw]", length="uavs"),
    ParamSpec("measurement.delay_variance", "double", "s_tau^2 [m^2]", 0.0, None, low_open=True),
    ParamSpec("measurement.doppler_variance", "double", "s_f^2 [m^2/s^2]", 0.0, None, low_open=True),
    ParamSpec("gradient.max_iterations", "integer", "projected-gradient iterations per step", 1, 10000),
    ParamSpec("gradient.max_backtracks", "integer", "step halvings tried per iteration", 0, 60),
    ParamSpec("gradient.tolerance", "double", "stop when the projected step is below this [rad]", 0.0, None, low_open=True),
    ParamSpec("global_search.grid_points", "integer", "grid points per UAV across [-C, C]", 2, 100000),
    ParamSpec("global_search.max_candidates", "integer", "largest candidate set evaluated per step", 2, 10_000_000),
    ParamSpec("receding.horizon", "integer", "osa-rh: steps planned ahead H", 1, 50),
    ParamSpec("receding.objective", "string", "osa-rh: sum (sum over the horizon) or terminal (last step) of the "
              "predicted position covariance trace; sum-full: of the whole covariance trace; max-eig: sum over "
              "the horizon of the position covariance's largest eigenvalue",
              choices=("sum", "terminal", "sum-full", "max-eig")),
    ParamSpec("receding.iterations", "integer", "osa-rh: projected-gradient iterations per step", 0, 10000),
    ParamSpec("receding.starts", "integer", "osa-rh: candidate plans refined by the gradient per step", 1, 1000),
    ParamSpec("receding.rates", "integer", "osa-rh: constant turn rates per UAV in the candidate lattice", 1, 101),
    ParamSpec("metrics.divergence_threshold", "double", "final position error above which a run diverged [m]", 0.0, None, low_open=True),
    ParamSpec("system.mode", "string", "lockstep (sim time, loop-closed steps) or realtime (wall-clock steps)", choices=MODES),
    ParamSpec("system.rate", "double", "realtime speed-up factor: a step lasts dt / rate seconds", 0.0, 1000.0, low_open=True),
    ParamSpec("system.deadline_fraction", "double", "realtime: fraction of a step after which the base updates with what arrived", 0.0, 1.0, low_open=True, high_open=True),
    ParamSpec("system.step_timeout", "double", "lockstep: wall seconds the base waits for a live UAV before closing a step without it", 0.0, 3600.0, low_open=True),
    ParamSpec("system.marker_rate", "double", "marker arrays on /visualization per wall second at most, from the "
              "sim and from the base (the first and last step always); 0: every step", 0.0, 1000.0),
    ParamSpec("system.diagnostics_rate", "double", "the base's link statuses per wall second at most besides "
              "every change of level (the filter status goes out every step); 0: every step", 0.0, 1000.0),
    ParamSpec("system.future_steps", "integer", "the base drops a measurement stamped more than this many steps after the step it collects", 0, 1000),
    ParamSpec("filter.gate_probability", "double", "chi-square (2 dof) NIS gate per UAV measurement pair; 1 disables the gate", 0.0, 1.0, low_open=True),
    ParamSpec("filter.nis_window", "integer", "steps over which the NIS is summed to detect divergence", 1, 100000),
    ParamSpec("filter.divergence_probability", "double", "the filter is diverging when the windowed NIS sum exceeds this chi-square quantile", 0.0, 1.0, low_open=True, high_open=True),
    ParamSpec("measurement.max_target_speed", "double", "speed bound of the target [m/s]: |f| <= 2 max_target_speed + V", 0.0, None, low_open=True),
    ParamSpec("uav.failsafe_steps", "integer", "realtime: steps flown without a command after which a UAV orbits (command-loss failsafe)", 1, 100000),
    ParamSpec("team.architecture", "string", "centralized (one base station fuses and steers) or decentralized "
              "(each UAV its own EKF, peer links, best-response headings; no base station)", choices=ARCHITECTURES),
    ParamSpec("team.links", "string", "decentralized: who hears whom; full (everyone), ring (UAV i and i +- 1), "
              "range (UAVs within team.comm_range)", choices=LINKS),
    ParamSpec("team.comm_range", "double", "decentralized, range links: largest distance of a peer link [m]",
              0.0, None, low_open=True),
    ParamSpec("team.best_response_rounds", "integer", "decentralized: best-response rounds per step on the "
              "neighbours' announced intents", 1, 100),
    ParamSpec("team.relay_rounds", "integer", "decentralized: packet rounds per step; each relays one hop "
              "further within the step (a ring of N hears everyone's step in N // 2)", 1, 100),
    ParamSpec("team.history_steps", "integer", "decentralized: steps a UAV keeps to fuse a late measurement "
              "by re-filtering (older ones are dropped and counted)", 1, 10000),
    ParamSpec("team.catch_up", "bool", "decentralized: a UAV that hears a peer again after missing it resends "
              "the records it holds of the steps it missed it (at most team.history_steps)"),
    ParamSpec("faults.link_loss_probability", "double", "injected, decentralized: probability per step that a "
              "directed peer link loses the step's messages (stream LINKS, receiver i)", 0.0, 1.0),
    ParamSpec("faults.link_outage_uav", "integer", "injected, decentralized: the UAV (1..N) whose links all drop "
              "for faults.link_outage_steps steps from faults.link_outage_start (0: none)", 0, 100000),
    ParamSpec("faults.link_outage_start", "integer", "injected, decentralized: the first step of the link outage",
              1, None),
    ParamSpec("faults.link_outage_steps", "integer", "injected, decentralized: the link outage's length in steps",
              0, None),
    ParamSpec("faults.outlier_probability", "double", "injected: probability per step that a UAV's (tau, f) is an outlier", 0.0, 1.0),
    ParamSpec("faults.outlier_sigmas", "double", "injected: outlier size in standard deviations (each of tau and f, random sign)", 0.0, None),
    ParamSpec("faults.dropout_probability", "double", "injected: probability per step that a UAV does not publish its measurement", 0.0, 1.0),
    ParamSpec("faults.nan_probability", "double", "injected: probability per step that a UAV publishes NaN as its measurement", 0.0, 1.0),
    ParamSpec("faults.delay_bias", "double", "injected: bias added to every tau [m]"),
    ParamSpec("faults.doppler_bias", "double", "injected: bias added to every f [m/s]"),
)
PARAMETER_SPECS: dict[str, ParamSpec] = {p.name: p for p in PARAMETERS}


@dataclass(frozen=True)
class Targets:
    """The targets, their echoes and the tracker's settings of a run (M targets; arrays float64, steps int),
    every value from the scenario's parameters (``_targets_of``; the defaults are the scenario file's)."""

    initial_states: np.ndarray      # (M, 4)
    process_noise_diag: np.ndarray  # (M, 4)
    appear_step: np.ndarray         # (M,)
    disappear_step: np.ndarray      # (M,), -1: never
    detection_probability: float
    clutter_rate: float
    clutter_delay_window: np.ndarray
    clutter_doppler_window: np.ndarray
    association: str
    initiation: str
    gate_probability: float
    confirm_hits: int
    confirm_window: int
    delete_misses: int
    birth_uavs: int
    tentative_weight: float
    ospa_cutoff: float
    ospa_order: float
    multi: bool                     # not the paper's one always-detected target without clutter (is_multi_target)

    @property
    def count(self) -> int:
        return int(self.initial_states.shape[0])

    @property
    def clutter_density(self) -> float:
        """False echoes per unit of delay x Doppler area, per UAV and step: ``clutter_rate / area``."""
        (d0, d1), (f0, f1) = self.clutter_delay_window, self.clutter_doppler_window
        return self.clutter_rate / ((d1 - d0) * (f1 - f0))

    def alive(self, step: int) -> np.ndarray:
        """Indices of the targets present at ``step``."""
        gone = (self.disappear_step >= 0) & (step > self.disappear_step)
        return np.flatnonzero((step >= self.appear_step) & ~gone)


@dataclass(frozen=True)
class Team:
    """How the UAVs are organised (``team.*``, ``faults.link_loss_probability``)."""

    architecture: str = "centralized"
    links: str = "full"
    comm_range: float = 1000.0
    best_response_rounds: int = 2
    history_steps: int = 10
    relay_rounds: int = 1
    link_loss_probability: float = 0.0
    catch_up: bool = True
    outage: tuple[int, int, int] = (-1, 0, 0)    # (UAV index, first step, steps): its links all down

    def isolated(self, k: int) -> int | None:
        """The UAV index whose links are all down in step k (``faults.link_outage_*``), or None."""
        uav, first, steps = self.outage
        return uav if uav >= 0 and first <= k < first + steps else None

    @property
    def decentralized(self) -> bool:
        return self.architecture == "decentralized"


@dataclass(frozen=True)
class Scenario:
    """Every number a run needs. Arrays are float64; positions are (N, 2)."""

    dt: float
    steps: int
    seed: int
    controller: str
    target_initial_state: np.ndarray
    process_noise_diag: np.ndarray
    initial_covariance_diag: np.ndarray
    uav_speed: float
    turn_limit: float
    uav_initial_positions: np.ndarray
    uav_initial_headings: np.ndarray
    delay_variance: float
    doppler_variance: float
    gradient_max_iterations: int
    gradient_max_backtracks: int
    gradient_tolerance: float
    global_grid_points: int
    global_max_candidates: int
    divergence_threshold: float
    mode: str = "lockstep"
    rate: float = 1.0
    deadline_fraction: float = 0.5
    step_timeout: float = 5.0
    future_steps: int = 1
    marker_rate: float = 10.0
    diagnostics_rate: float = 1.0
    gate_probability: float = 0.9999
    nis_window: int = 20
    divergence_probability: float = 0.999
    max_target_speed: float = 100.0
    failsafe_steps: int = 3
    receding_horizon: int = 3
    receding_objective: str = "sum"
    receding_iterations: int = 4
    receding_starts: int = 2
    receding_rates: int = 5
    faults: dict = field(default_factory=dict, compare=False)  # "outlier_probability", ... (faults.* without the prefix)
    targets: Targets | None = field(default=None, compare=False)
    team: Team = field(default_factory=Team, compare=False)
    parameters: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_uavs(self) -> int:
        return int(self.uav_initial_positions.shape[0])

    @property
    def n_targets(self) -> int:
        return 1 if self.targets is None else self.targets.count

    @property
    def multi_target(self) -> bool:
        """True for a run with many targets, missed echoes, clutter or tracks born from echoes."""
        return self.targets is not None and self.targets.multi

    @property
    def transition(self) -> np.ndarray:
        """A of the constant-velocity model."""
        return transition_matrix(self.dt)

    @property
    def process_noise(self) -> np.ndarray:
        return np.diag(self.process_noise_diag)

    @property
    def initial_covariance(self) -> np.ndarray:
        return np.diag(self.initial_covariance_diag)

    @property
    def measurement_variances(self) -> np.ndarray:
        """diag(R) in the order [tau_1..tau_N, f_1..f_N]."""
        n = self.n_uavs
        return np.concatenate([np.full(n, self.delay_variance), np.full(n, self.doppler_variance)])

    def with_parameters(self, **overrides: Any) -> "Scenario":
        """A new validated scenario with some dotted parameters replaced."""
        merged = dict(self.parameters)
        merged.update({k.replace("__", "."): v for k, v in overrides.items()})
        return scenario_from_parameters(merged)


def flatten_parameters(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping to dotted keys, the way rclpy names parameters from a params file."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name + "."))
        else:
            flat[name] = value
    return flat


#: libyaml's parser with PyYAML's safe constructor (the same values as ``yaml.safe_load``): the pure-Python
#: parser would add 43 ms to every node's start-up for the paper scenario's file
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_params_file(path: str | os.PathLike) -> dict[str, Any]:
    """The flattened ``/**`` ros__parameters of a ROS 2 params file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc.strerror or exc}") from exc
    try:
        document = yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario file {path} is not valid YAML: {exc}") from exc
    if not isinstance(document, Mapping):
        raise ScenarioError(f"scenario file {path}: expected a mapping like '/**: {{ros__parameters: ...}}'")
    section = document.get("/**")
    if not isinstance(section, Mapping) or not isinstance(section.get("ros__parameters"), Mapping):
        raise ScenarioError(f"scenario file {path}: no '/**: ros__parameters:' section")
    return flatten_parameters(section["ros__parameters"])


def _expected_length(spec: ParamSpec, size: int, n_uavs: int | None, n_targets: int | None):
    """The entry count ``spec`` requires of an array of ``size`` entries (None: any)."""
    if spec.length == "uavs":
        return n_uavs
    if spec.length == "targets":
        return n_targets
    if spec.length == "states":
        return size if size >= 4 and size % 4 == 0 else 4 * max(1, (size + 3) // 4)
    if spec.length == "shared_or_targets":
        return 4 if size == 4 or n_targets is None else 4 * n_targets
    return spec.length


def _coerce(spec: ParamSpec, value: Any, n_uavs: int | None, n_targets: int | None = None) -> Any:
    """Check one value against its spec; return it in canonical Python form."""
    where = f"parameter '{spec.name}'"
    if spec.kind == "string":
        if not isinstance(value, str):
            raise ScenarioError(f"{where} must be a string ({spec.allowed()}), got {value!r}", spec.name)
        if spec.choices and value not in spec.choices:
            raise ScenarioError(f"{where} is {value!r}; allowed: {spec.allowed()}", spec.name)
        return value
    if spec.kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ScenarioError(f"{where} must be true or false, got {value!r}", spec.name)
        return bool(value)
    if spec.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ScenarioError(f"{where} must be an integer ({spec.allowed()}), got {value!r}", spec.name)
        if not spec.check_number(float(value)):
            raise ScenarioError(f"{where} is {value}; allowed: {spec.allowed()}", spec.name)
        return int(value)
    if spec.kind == "double":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ScenarioError(f"{where} must be a number ({spec.allowed()}), got {value!r}", spec.name)
        if not spec.check_number(float(value)):
            raise ScenarioError(f"{where} is {value}; allowed: {spec.allowed()}", spec.name)
        return float(value)
    # double_array, integer_array
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ScenarioError(f"{where} must be a list of numbers ({spec.allowed()}), got {value!r}", spec.name)
    items = list(value)
    number = (int, np.integer) if spec.kind == "integer_array" else (int, float, np.integer, np.floating)
    if any(isinstance(v, bool) or not isinstance(v, number) for v in items):
        what = "integers" if spec.kind == "integer_array" else "numbers"
        raise ScenarioError(f"{where} must hold {what} only, got {value!r}", spec.name)
    arr = np.asarray(items, dtype=int if spec.kind == "integer_array" else float)
    expected = _expected_length(spec, arr.size, n_uavs, n_targets)
    if expected is not None and arr.shape != (expected,):
        raise ScenarioError(f"{where} has {arr.size} entries; expected {expected} ({spec.allowed()})", spec.name)
    bad = [v for v in arr.tolist() if not spec.check_number(float(v))]
    if bad:
        raise ScenarioError(f"{where} holds {bad[0]}; allowed: {spec.allowed()}", spec.name)
    return arr


def _check_controller(name: str) -> None:
    """A controller name that does not resolve is a bad parameter (refused before anything starts)."""
    try:
        resolve_controller(name)
    except ControllerNameError as exc:
        raise ScenarioError(f"parameter 'controller': {exc}", "controller") from exc


def _check_many_targets(v: dict, n_uavs: int) -> None:
    """The cross-checks of the multi-target keys, and the controller's name against the kind of run."""
    for key in ("measurement.clutter_delay_window", "measurement.clutter_doppler_window"):
        if not v[key][0] < v[key][1]:
            raise ScenarioError(f"parameter '{key}' is {v[key].tolist()}; allowed: [low, high] with low < high", key)
    if v["tracker.confirm_hits"] > v["tracker.confirm_window"]:
        raise ScenarioError(f"parameter 'tracker.confirm_hits' is {v['tracker.confirm_hits']}: more than "
                            f"'tracker.confirm_window' ({v['tracker.confirm_window']})", "tracker.confirm_hits")
    appear, disappear = v["target.appear_step"], v["target.disappear_step"]
    for j, (a, d) in enumerate(zip(appear.tolist(), disappear.tolist())):
        if d != -1 and d < a:
            raise ScenarioError(f"parameter 'target.disappear_step' of target {j} is {d}, before its "
                                f"appear_step {a}", "target.disappear_step")
    if v["tracker.initiation"] == "echoes" and n_uavs < 2:
        raise ScenarioError("parameter 'tracker.initiation' is 'echoes', which needs at least 2 UAVs",
                            "tracker.initiation")
    name = v["controller"]
    if is_multi_target(v):
        if name not in TEAM_CONTROLLERS:
            raise ScenarioError(f"parameter 'controller' is {name!r}: a run with many targets, missed echoes "
                                f"or clutter flies one of {', '.join(TEAM_CONTROLLERS)}", "controller")
    elif name == "nearest":
        raise ScenarioError("parameter 'controller' is 'nearest', a controller of many targets (it assigns "
                            "each UAV to its nearest track); this scenario has one target", "controller")
    else:
        _check_controller(name)
    _check_team(v)


def _check_team(v: dict) -> None:
    """The decentralized team flies the paper's one target with a built-in objective."""
    if v["team.architecture"] != "decentralized":
        return
    if is_multi_target(v):
        raise ScenarioError("parameter 'team.architecture' is 'decentralized', which flies the paper's one "
                            "target only (no many targets, misses, clutter or births)", "team.architecture")
    if v["controller"] not in DECENTRALIZED_CONTROLLERS:
        raise ScenarioError(f"parameter 'controller' is {v['controller']!r}: a decentralized team flies one of "
                            f"{', '.join(DECENTRALIZED_CONTROLLERS)} by best response", "controller")
    n = len(v["uav.initial_x"])
    if v["faults.link_outage_uav"] > n:
        raise ScenarioError(f"parameter 'faults.link_outage_uav' is {v['faults.link_outage_uav']}; allowed: 0 (none) "
                            f"or a UAV of the team, 1..{n}", "faults.link_outage_uav")


def is_multi_target(v: Mapping[str, Any]) -> bool:
    """True unless the run is the paper's: one target from step 0 on, every echo detected, no clutter,
    the track started from its prior."""
    return bool(len(v["target.initial_state"]) != 4 or v["measurement.detection_probability"] < 1.0
                or v["measurement.clutter_rate"] > 0.0 or v["tracker.initiation"] != "prior"
                or np.any(np.asarray(v["target.appear_step"]) != 0)
                or np.any(np.asarray(v["target.disappear_step"]) != -1))


def scenario_from_parameters(params: Mapping[str, Any]) -> Scenario:
    """Validate a complete flat parameter mapping and build the Scenario."""
    unknown = sorted(k for k in params if k not in PARAMETER_SPECS and k not in ROS_RESERVED_KEYS)
    if unknown:
        known = ", ".join(PARAMETER_SPECS)
        raise ScenarioError(f"unknown parameter '{unknown[0]}' (known: {known})", unknown[0])
    missing = [name for name in PARAMETER_SPECS if name not in params]
    if missing:
        raise ScenarioError(f"parameter '{missing[0]}' is missing", missing[0])
    xs = params["uav.initial_x"]
    n_uavs = len(xs) if hasattr(xs, "__len__") and not isinstance(xs, str) else None
    if n_uavs is not None and n_uavs < 1:
        raise ScenarioError("parameter 'uav.initial_x' must list at least 1 UAV (N >= 1)", "uav.initial_x")
    states = params["target.initial_state"]
    n_targets = len(states) // 4 if hasattr(states, "__len__") and not isinstance(states, str) else None
    v = {name: _coerce(spec, params[name], n_uavs, n_targets) for name, spec in PARAMETER_SPECS.items()}
    _check_many_targets(v, n_uavs)
    canonical = {k: (val.tolist() if isinstance(val, np.ndarray) else val) for k, val in v.items()}
    return Scenario(
        dt=v["dt"],
        steps=v["steps"],
        seed=v["seed"],
        controller=v["controller"],
        target_initial_state=v["target.initial_state"][:4],
        process_noise_diag=v["target.process_noise_diag"][:4],
        initial_covariance_diag=v["filter.initial_covariance_diag"],
        uav_speed=v["uav.speed"],
        turn_limit=v["uav.turn_limit"],
        uav_initial_positions=np.column_stack([v["uav.initial_x"], v["uav.initial_y"]]),
        uav_initial_headings=v["uav.initial_heading"],
        delay_variance=v["measurement.delay_variance"],
        doppler_variance=v["measurement.doppler_variance"],
        gradient_max_iterations=v["gradient.max_iterations"],
        gradient_max_backtracks=v["gradient.max_backtracks"],
        gradient_tolerance=v["gradient.tolerance"],
        global_grid_points=v["global_search.grid_points"],
        global_max_candidates=v["global_search.max_candidates"],
        divergence_threshold=v["metrics.divergence_threshold"],
        mode=v["system.mode"],
        rate=v["system.rate"],
        deadline_fraction=v["system.deadline_fraction"],
        step_timeout=v["system.step_timeout"],
        future_steps=v["system.future_steps"],
        marker_rate=v["system.marker_rate"],
        diagnostics_rate=v["system.diagnostics_rate"],
        gate_probability=v["filter.gate_probability"],
        nis_window=v["filter.nis_window"],
        divergence_probability=v["filter.divergence_probability"],
        max_target_speed=v["measurement.max_target_speed"],
        failsafe_steps=v["uav.failsafe_steps"],
        receding_horizon=v["receding.horizon"],
        receding_objective=v["receding.objective"],
        receding_iterations=v["receding.iterations"],
        receding_starts=v["receding.starts"],
        receding_rates=v["receding.rates"],
        faults={k[len("faults."):]: val for k, val in v.items() if k.startswith("faults.")},
        targets=_targets_of(v),
        team=Team(architecture=v["team.architecture"], links=v["team.links"], comm_range=v["team.comm_range"],
                  best_response_rounds=v["team.best_response_rounds"], history_steps=v["team.history_steps"],
                  relay_rounds=v["team.relay_rounds"], link_loss_probability=v["faults.link_loss_probability"],
                  catch_up=v["team.catch_up"], outage=(v["faults.link_outage_uav"] - 1, v["faults.link_outage_start"],
                                                       v["faults.link_outage_steps"])),
        parameters=canonical,
    )


def _targets_of(v: dict) -> "Targets":
    states = v["target.initial_state"].reshape(-1, 4)
    noise = v["target.process_noise_diag"].reshape(-1, 4)
    return Targets(
        initial_states=states, process_noise_diag=np.broadcast_to(noise, states.shape).copy(),
        appear_step=v["target.appear_step"], disappear_step=v["target.disappear_step"],
        detection_probability=v["measurement.detection_probability"], clutter_rate=v["measurement.clutter_rate"],
        clutter_delay_window=v["measurement.clutter_delay_window"],
        clutter_doppler_window=v["measurement.clutter_doppler_window"],
        association=v["tracker.association"], initiation=v["tracker.initiation"],
        gate_probability=v["tracker.gate_probability"], confirm_hits=v["tracker.confirm_hits"],
        confirm_window=v["tracker.confirm_window"], delete_misses=v["tracker.delete_misses"],
        birth_uavs=v["tracker.birth_uavs"], tentative_weight=v["tracker.tentative_weight"],
        ospa_cutoff=v["metrics.ospa_cutoff"], ospa_order=v["metrics.ospa_order"], multi=is_multi_target(v))


def load_scenario(path: str | os.PathLike | None = None, **overrides: Any) -> Scenario:
    """Defaults from the packaged paper scenario, then ``path``'s keys, then ``overrides``.

    ``overrides`` use dotted names with ``__`` for the dot (``uav__speed=12``) or
    may be passed as a dict via ``load_scenario(path, **{"uav.speed": 12})``.
    """
    params = read_params_file(DEFAULT_SCENARIO_FILE)
    if path is not None:
        given = read_params_file(path)
        unknown = sorted(k for k in given if k not in PARAMETER_SPECS and k not in ROS_RESERVED_KEYS)
        if unknown:
            raise ScenarioError(f"{path}: unknown parameter '{unknown[0]}'", unknown[0])
        params.update(given)
    params.update({k.replace("__", "."): val for k, val in overrides.items()})
    return scenario_from_parameters(params)


def default_formation(n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial positions (N, 2) and headings (N,) for N UAVs.

    N = 2 is the paper's pair. Otherwise the UAVs start evenly spaced on a circle
    of radius 300 m about the base, the first at 45 degrees, each heading
    counter-clockwise along the circle (heading = bearing + pi/2).
    """
    if n_uavs < 1:
        raise ScenarioError(f"the number of UAVs must be at least 1, got {n_uavs}", "uavs")
    if n_uavs == 2:
        return np.array([[250.0, 250.0], [200.0, 200.0]]), np.array([5 * np.pi / 18, np.pi / 6])
    bearings = np.pi / 4 + 2 * np.pi * np.arange(n_uavs) / n_uavs
    positions = 300.0 * np.column_stack([np.cos(bearings), np.sin(bearings)])
    headings = np.mod(bearings + np.pi / 2 + np.pi, 2 * np.pi) - np.pi
    return positions, headings


def formation_parameters(n_uavs: int) -> dict[str, list]:
    """The ``uav.initial_*`` parameters of ``default_formation(n_uavs)``."""
    positions, headings = default_formation(n_uavs)
    return {"uav.initial_x": positions[:, 0].tolist(), "uav.initial_y": positions[:, 1].tolist(),
            "uav.initial_heading": headings.tolist()}


def with_formation(scenario: Scenario, n_uavs: int) -> Scenario:
    """The scenario flown by ``n_uavs`` UAVs in the default formation."""
    return scenario.with_parameters(**formation_parameters(n_uavs))


def default_target_spread(first_state: np.ndarray, count: int) -> np.ndarray:
    """States (count, 4) of ``count`` targets: the first is ``first_state``; target j starts on the first's
    range circle about the base, its position and velocity rotated by ``2 pi j / count`` (counter-clockwise),
    so that the targets of the paper's first (1.41 km out) are 2.4 km apart at M = 3."""
    first = np.asarray(first_state, dtype=float)
    out = np.empty((count, 4))
    for j in range(count):
        a = 2.0 * math.pi * j / count
        c, s = math.cos(a), math.sin(a)
        rotation = np.array([[c, -s], [s, c]])
        out[j, :2], out[j, 2:] = rotation @ first[:2], rotation @ first[2:]
    return out


def target_parameters(scenario: Scenario, count: int) -> dict[str, list]:
    """The ``target.*`` parameters of ``count`` targets: the scenario's first ``count``, then
    ``default_target_spread``'s (the shared process noise, or the first target's; present throughout)."""
    if count < 1:
        raise ScenarioError(f"the number of targets must be at least 1 (M >= 1), got {count}", "targets")
    t = scenario.targets
    keep = min(count, t.count)
    states = default_target_spread(t.initial_states[0], count)
    states[:keep] = t.initial_states[:keep]
    noise = scenario.parameters["target.process_noise_diag"]
    if len(noise) > 4:
        noise = np.vstack([t.process_noise_diag[:keep], np.repeat(t.process_noise_diag[:1], count - keep, axis=0)])
        noise = noise.ravel().tolist()
    return {"target.initial_state": states.ravel().tolist(), "target.process_noise_diag": noise,
            "target.appear_step": np.concatenate([t.appear_step[:keep], np.zeros(count - keep, dtype=int)]).tolist(),
            "target.disappear_step": np.concatenate([t.disappear_step[:keep],
                                                     np.full(count - keep, -1, dtype=int)]).tolist()}


def with_targets(scenario: Scenario, count: int) -> Scenario:
    """The scenario with ``count`` targets (``target_parameters``)."""
    if count == scenario.n_targets:
        return scenario
    return scenario.with_parameters(**target_parameters(scenario, count))


def with_overrides(scenario: Scenario, uavs: int | None = None, targets: int | None = None,
                   detection_probability: float | None = None, clutter_rate: float | None = None,
                   controller: str | None = None) -> Scenario:
    """The command line's overrides of a run (``--uavs``, ``--targets``, ``--detection-probability``,
    ``--clutter-rate``, ``--controller``), validated together (a many-targets controller needs the targets
    given with it); a bad value is a ScenarioError naming it."""
    given: dict[str, Any] = {}
    if uavs is not None:
        if uavs < 1:
            raise ScenarioError(f"--uavs must be at least 1 (N >= 1), got {uavs}", "uavs")
        if uavs != scenario.n_uavs:
            given.update(formation_parameters(uavs))
    if targets is not None:
        if targets < 1:
            raise ScenarioError(f"--targets must be at least 1 (M >= 1), got {targets}", "targets")
        if targets != scenario.n_targets:
            given.update(target_parameters(scenario, targets))
    for key, value in (("measurement.detection_probability", detection_probability),
                       ("measurement.clutter_rate", clutter_rate), ("controller", controller)):
        if value is not None:
            given[key] = value
    return scenario.with_parameters(**given) if given else scenario


def params_document(scenario: Scenario) -> dict:
    """The scenario as a ROS 2 params-file document (``/**: ros__parameters:``), nested by dots."""
    tree: dict[str, Any] = {}
    for name, value in scenario.parameters.items():
        node = tree
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return {"/**": {"ros__parameters": tree}}


def write_params_file(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write the scenario as a params file atomically (temp file + rename)."""
    return write_atomic(path, lambda stream: yaml.safe_dump(params_document(scenario), stream, sort_keys=False))
