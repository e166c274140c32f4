"""The heading-controller interface: what a controller receives each step and what it returns.

A controller is a class. The project constructs it once per run as ``Cls(model)`` with a
:class:`ControlModel`, then calls ``plan(step)`` once per step with a :class:`ControlStep`:

* ``step.state``, ``step.covariance``: the predicted target state ``x-_k = [x, y, vx, vy]``
  (m, m/s, ENU map frame) and its covariance ``P-_k`` (4 x 4), i.e. after the time update,
  before the measurements of step k;
* ``step.positions`` (N, 2), ``step.headings`` (N,): where each UAV is after step k-1 and the
  heading (REP-103 yaw, rad) it flew during step k-1;
* ``step.active``: indices of the UAVs that will measure in step k (a lost UAV is left out;
  whatever is returned for it is ignored and it holds its heading);
* ``step.index``: k.

``plan`` returns the N headings [rad] to fly during step k: an array-like of shape (N,), or a
:class:`Decision` (headings plus the objective value and evaluation count, for the record).
The project wraps every controller in :class:`GuardedController`, which clamps each heading
to within the turn limit C of the previous one (``uav.limit_heading``: the UAV would clamp it
anyway, the record then shows what is flown), holds the previous headings of inactive UAVs,
and turns a controller that raises, or returns a wrong shape or a non-finite heading, into a
recorded fault (``faults``, ``last_fault``) with every UAV holding its heading: a faulty
controller never stops the base station. The model is the filter's own:
``transition`` A and ``process_noise`` Q of ``x_k = A x_{k-1} + w``, ``measurement_variances``
diag(R) ordered ``[tau_1..tau_N, f_1..f_N]``, the UAV speed V, the step dt and C.

The arrays handed to ``plan`` are read-only copies. Subclassing :class:`HeadingController`
is optional: any class with this constructor and ``plan`` works. ``none``, ``osa``, ``mem``,
``osa-global``, ``mem-global`` (controllers.py) and ``osa-rh`` (receding.py) implement this interface;
``controller_registry.make_controller`` builds one by name and guards it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .uav import limit_heading, limit_headings


@dataclass(frozen=True)
class Decision:
    """The headings chosen for one step and the objective there."""

    headings: np.ndarray
    cost: float          # osa: tr(P-_{k+1}) [m^2 + m^2/s^2]; mem: -log det S; none: nan
    evaluations: int     # candidate heading sets evaluated


@dataclass(frozen=True)
class ControlModel:
    """What a controller knows of the system, fixed for the run."""

    n_uavs: int
    speed: float                     # V [m/s]
    dt: float                        # step length [s]
    turn_limit: float                # C [rad per step]
    measurement_variances: np.ndarray  # diag R, [tau_1..tau_N, f_1..f_N] [m^2, m^2/s^2]
    transition: np.ndarray           # A (4, 4)
    process_noise: np.ndarray        # Q (4, 4)
    scenario: object = None          # the whole Scenario, for controllers that read more of it


@dataclass(frozen=True)
class ControlStep:
    """One step's input to ``plan`` (see the module docstring)."""

    index: int
    state: np.ndarray        # x-_k (4,)
    covariance: np.ndarray   # P-_k (4, 4)
    positions: np.ndarray    # (N, 2) after step k-1
    headings: np.ndarray     # (N,) flown during step k-1
    active: np.ndarray       # indices of the UAVs that will measure


class HeadingController:
    """Optional base class of a controller: keeps the model; subclasses implement ``plan``."""

    def __init__(self, model: ControlModel):
        self.model = model

    def plan(self, step: ControlStep):
        """Headings (N,) for step ``step.index``, or a :class:`Decision`."""
        raise NotImplementedError


def model_of(scenario) -> ControlModel:
    """The :class:`ControlModel` of a Scenario."""
    return ControlModel(scenario.n_uavs, float(scenario.uav_speed), float(scenario.dt), float(scenario.turn_limit),
                        np.asarray(scenario.measurement_variances, dtype=float), scenario.transition,
                        scenario.process_noise, scenario)


def _read_only(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.flags.writeable = False
    return out


class GuardedController:
    """The project's side of the interface: builds the step, calls ``plan``, checks, clamps, records faults.

    ``choose`` is what the Tracker (base station, offline simulation) calls each step.
    Attributes of the wrapped controller are reachable through this object.
    """

    def __init__(self, name: str, implementation, model: ControlModel):
        self.name = name
        self.implementation = implementation
        self.model = model
        self.faults = 0
        self.last_fault: str | None = None
        self.clamped = 0
        self.steps = 0

    def __getattr__(self, item):
        if item == "implementation":
            raise AttributeError(item)
        return getattr(self.implementation, item)

    def choose(self, state_pred, cov_pred, prev_positions, prev_headings, active=None, index: int | None = None
               ) -> Decision:
        prev = np.asarray(prev_headings, dtype=float)
        n = prev.size
        active_idx = np.arange(n) if active is None else np.asarray(active, dtype=int)
        self.steps += 1
        step = ControlStep(self.steps if index is None else int(index), _read_only(state_pred), _read_only(cov_pred),
                           _read_only(prev_positions), _read_only(prev), _read_only(active_idx).astype(int))
        try:
            out = self.implementation.plan(step)
        except Exception as exc:   # a user's controller must never stop the base: record it, hold heading
            return self._fault(f"step {step.index}: plan raised {type(exc).__name__}: {exc}", prev)
        if isinstance(out, Decision):
            raw, cost, evaluations = out.headings, out.cost, out.evaluations
        else:
            raw, cost, evaluations = out, float("nan"), 0
        try:
            headings = np.array(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            return self._fault(f"step {step.index}: plan returned {type(raw).__name__}, not headings ({exc})", prev)
        if headings.shape != (n,):
            return self._fault(f"step {step.index}: plan returned shape {headings.shape}, expected ({n},)", prev)
        if not np.all(np.isfinite(headings[active_idx])):
            return self._fault(f"step {step.index}: plan returned non-finite headings {headings.tolist()}", prev)
        flown = prev.copy()
        for i in active_idx.tolist():
            flown[i], clamped = limit_heading(prev[i], headings[i], self.model.turn_limit)
            self.clamped += int(clamped)
        return Decision(flown, float(cost), int(evaluations))

    @property
    def stacks(self) -> bool:
        """Whether the implementation plans for S filters in one call (``choose_many``, every UAV active)."""
        return hasattr(self.implementation, "choose_many")

    def choose_many(self, states, covariances, prev_positions, prev_headings, index: int | None = None) -> Decision:
        """``choose`` for S stacked filters with every UAV active, by the implementation's
        ``choose_many``: a Decision of arrays (S, N), (S,), (S,). Each filter's headings are
        what ``choose`` gives it alone; a filter with non-finite headings holds its own."""
        return choose_many_together([self], [np.shape(prev_headings)[0]], _one_plan, states, covariances,
                                    prev_positions, prev_headings, index)[0]

    def _accept_many(self, prev, headings, cost, evaluations, label) -> Decision:
        """The checks of ``choose_many`` on its own filters' rows of a plan."""
        bad = ~np.all(np.isfinite(headings), axis=1)
        for i in np.flatnonzero(bad):
            self._fault(f"step {label}: plan returned non-finite headings {headings[i].tolist()}", prev[i])
            headings[i], cost[i], evaluations[i] = prev[i], np.nan, 0
        flown, clamped = limit_headings(prev, headings, self.model.turn_limit)
        self.clamped += int(np.count_nonzero(clamped & ~bad[:, None]))
        return Decision(flown, cost, evaluations)

    def _fault(self, message: str, prev: np.ndarray) -> Decision:
        self.faults += 1
        self.last_fault = f"controller {self.name}: {message}"
        return Decision(prev.copy(), float("nan"), 0)


def _one_plan(implementations, sizes, *inputs):
    return implementations[0].choose_many(*inputs)


def choose_many_together(guards, sizes, plan, states, covariances, prev_positions, prev_headings,
                         index: int | None = None) -> list:
    """``GuardedController.choose_many`` of each of ``guards`` on its block of the rows (the first
    ``sizes[0]`` rows are ``guards[0]``'s, and so on), planned by one call
    ``plan(implementations, sizes, states, covariances, prev_positions, prev_headings)`` (a Decision
    of arrays over all rows, e.g. ``controllers.choose_blocks``); one Decision per guard."""
    prev = np.array(prev_headings, dtype=float)
    bounds = np.cumsum([0] + [int(size) for size in sizes]).tolist()
    blocks = [slice(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:])]
    labels = []
    for guard in guards:
        guard.steps += 1
        labels.append(guard.steps if index is None else int(index))
    try:
        out = plan([guard.implementation for guard in guards], list(sizes), _read_only(states),
                   _read_only(covariances), _read_only(prev_positions), _read_only(prev))
        headings = np.array(out.headings, dtype=float)
    except Exception as exc:   # as in choose: record it, every UAV holds heading
        decisions = []
        for guard, label, block in zip(guards, labels, blocks):
            guard._fault(f"step {label}: choose_many raised {type(exc).__name__}: {exc}", prev[block])
            count = block.stop - block.start
            decisions.append(Decision(prev[block], np.full(count, np.nan), np.zeros(count, dtype=int)))
        return decisions
    cost = np.array(out.cost, dtype=float)
    evaluations = np.array(out.evaluations, dtype=int)
    return [guard._accept_many(prev[block], headings[block], cost[block], evaluations[block], label)
            for guard, label, block in zip(guards, labels, blocks)]
