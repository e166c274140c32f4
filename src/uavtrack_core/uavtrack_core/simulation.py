"""Offline simulation: one call runs a scenario for a seed and a controller.

Step k = 1..T, in the paper's order: the truth moves; the base predicts and
chooses ``Psi_k``; each UAV flies the step with it and measures ``z_k`` at its new
position; the base updates. Headings cross the message boundary as quaternions
(``yaw_through_quaternion``) exactly as in the ROS system.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .agents import TargetTruth, Tracker, UavAgent
from .angles import yaw_through_quaternion


@dataclass
class Run:
    """Per-step record of one run; index 0 is the initial state (NaN where nothing happened yet)."""

    controller: str
    seed: int
    dt: float
    truth: np.ndarray           # (T+1, 4)
    estimate: np.ndarray        # (T+1, 4)
    covariance: np.ndarray      # (T+1, 4, 4)
    uav_positions: np.ndarray   # (T+1, N, 2)
    uav_headings: np.ndarray    # (T+1, N)
    commands: np.ndarray        # (T+1, N) headings the base sent
    measurements: np.ndarray    # (T+1, 2N) [tau_1..tau_N, f_1..f_N]
    nis: np.ndarray             # (T+1,)
    cost: np.ndarray            # (T+1,) controller objective at the chosen headings
    shadow_cost: np.ndarray     # (T+1,) the shadow controller's objective at the same state (or NaN)
    step_seconds: np.ndarray    # (T+1,) base station compute per step (predict, control, update)
    controller_faults: int = 0  # steps whose controller raised or returned bad headings (every UAV held heading)
    controller_last_fault: str | None = None
    controller_clamped: int = 0  # headings the project clamped to the turn limit

    @property
    def steps(self) -> int:
        return self.truth.shape[0] - 1

    @property
    def times(self) -> np.ndarray:
        return self.dt * np.arange(self.steps + 1)

    def position_errors(self) -> np.ndarray:
        """``||(x, y) - (x^, y^)||`` per step."""
        return np.linalg.norm(self.truth[:, :2] - self.estimate[:, :2], axis=1)


def simulate(scenario, controller: str | None = None, seed: int | None = None, steps: int | None = None,
             shadow: str | None = None) -> Run:
    """Run ``scenario`` (its own controller/seed/steps unless given).

    ``shadow`` names a second controller evaluated at every step's state without
    being flown (its objective goes to ``Run.shadow_cost``): how the benchmark
    measures the gap between the gradient and the global search.
    """
    controller = scenario.controller if controller is None else controller
    seed = scenario.seed if seed is None else int(seed)
    steps = scenario.steps if steps is None else int(steps)
    n = scenario.n_uavs

    truth = TargetTruth(scenario, seed)
    uavs = [UavAgent(scenario, i, seed) for i in range(n)]
    tracker = Tracker(scenario, controller, seed)
    shadow_controller = Tracker(scenario, shadow, seed).controller if shadow else None

    rec = Run(
        controller=controller, seed=seed, dt=scenario.dt,
        truth=np.empty((steps + 1, 4)), estimate=np.empty((steps + 1, 4)),
        covariance=np.empty((steps + 1, 4, 4)), uav_positions=np.empty((steps + 1, n, 2)),
        uav_headings=np.empty((steps + 1, n)), commands=np.full((steps + 1, n), np.nan),
        measurements=np.full((steps + 1, 2 * n), np.nan), nis=np.full(steps + 1, np.nan),
        cost=np.full(steps + 1, np.nan), shadow_cost=np.full(steps + 1, np.nan),
        step_seconds=np.full(steps + 1, np.nan),
    )
    rec.truth[0] = truth.state
    rec.estimate[0], rec.covariance[0] = tracker.state, tracker.covariance
    rec.uav_positions[0] = [u.position for u in uavs]
    rec.uav_headings[0] = [u.heading for u in uavs]

    seen_positions = np.array([u.position for u in uavs])
    seen_headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
    for k in range(1, steps + 1):
        target = truth.step()
        decision = tracker.plan(seen_positions, seen_headings)
        plan_seconds = tracker.plan_seconds
        if shadow_controller is not None:
            rec.shadow_cost[k] = shadow_controller.choose(tracker.state_pred, tracker.cov_pred,
                                                          seen_positions, seen_headings).cost
        z = np.empty(2 * n)
        for i, uav in enumerate(uavs):
            uav.fly(yaw_through_quaternion(decision.headings[i]))
            z[i], z[n + i] = uav.measure(target)
        seen_positions = np.array([u.position for u in uavs])
        seen_headings = np.array([yaw_through_quaternion(u.heading) for u in uavs])
        started = time.perf_counter()
        result = tracker.update(z, seen_positions, seen_headings)
        rec.step_seconds[k] = plan_seconds + time.perf_counter() - started

        rec.truth[k] = target
        rec.estimate[k], rec.covariance[k] = result.state, result.covariance
        rec.uav_positions[k] = seen_positions
        rec.uav_headings[k] = [u.heading for u in uavs]
        rec.commands[k] = decision.headings
        rec.measurements[k] = z
        rec.nis[k] = result.nis
        rec.cost[k] = decision.cost
    guard = tracker.controller
    rec.controller_faults, rec.controller_last_fault, rec.controller_clamped = guard.faults, guard.last_fault, guard.clamped
    return rec
