"""The three actors of a run as plain objects: the target truth, a UAV, the base station's tracker.

The ROS nodes wrap exactly these classes and the offline simulation drives them
directly, so both compute the same numbers for the same seed.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import ekf, gating, random_streams
from .controller_api import Decision
from .controller_registry import make_controller
from .target import propagate_truth
from .uav import fly as uav_fly
from .uav import heading_vector, limit_heading


def clean_measurement(target_state, position, velocity) -> np.ndarray:
    """Noise-free ``(tau, f)`` of one target at one receiver (``bistatic.measure``'s formulas, in scalars)."""
    x, y, vx, vy = np.asarray(target_state, dtype=float).tolist()
    px, py = np.asarray(position, dtype=float).tolist()
    ux, uy = np.asarray(velocity, dtype=float).tolist()
    r0 = math.sqrt(x * x + y * y)
    dx, dy = x - px, y - py
    ri = math.sqrt(dx * dx + dy * dy)
    return np.array([r0 + ri, (vx * x + vy * y) / r0 + ((vx - ux) * dx + (vy - uy) * dy) / ri])


class TargetTruth:
    """The perturbed constant-velocity target of a seed (stream TRUTH)."""

    def __init__(self, scenario, seed: int):
        self.transition = scenario.transition
        self.noise_factor = np.linalg.cholesky(scenario.process_noise) if np.any(scenario.process_noise_diag) \
            else np.zeros((4, 4))
        self.rng = random_streams.stream(seed, random_streams.TRUTH)
        self.state = np.array(scenario.target_initial_state, dtype=float)
        self.step_index = 0

    def step(self) -> np.ndarray:
        """Advance one step and return the new state."""
        self.state = propagate_truth(self.state, self.transition, self.noise_factor, self.rng)
        self.step_index += 1
        return self.state


class UavAgent:
    """UAV ``index``: flies commanded headings within its own turn limit and measures (stream MEASUREMENT, index)."""

    def __init__(self, scenario, index: int, seed: int):
        if not 0 <= index < scenario.n_uavs:
            raise ValueError(f"UAV index {index} outside 0..{scenario.n_uavs - 1}")
        self.index = index
        self.speed = scenario.uav_speed
        self.dt = scenario.dt
        self.turn_limit = scenario.turn_limit
        self.position = np.array(scenario.uav_initial_positions[index], dtype=float)
        self.heading = float(scenario.uav_initial_headings[index])
        self.velocity = self.speed * heading_vector(self.heading)
        self.noise_std = np.sqrt([scenario.delay_variance, scenario.doppler_variance])
        self.rng = random_streams.stream(seed, random_streams.MEASUREMENT, index)
        self.step_index = 0
        self.clamped_commands = 0

    def fly(self, commanded_heading: float) -> None:
        """Turn towards the command (clamped to the turn limit) and fly one step."""
        heading, clamped = limit_heading(self.heading, commanded_heading, self.turn_limit)
        self.clamped_commands += int(clamped)
        self.heading = heading
        # uav.fly itself, so that anyone replaying the flight with it gets these numbers bit for bit
        self.position, self.velocity = uav_fly(self.position, heading, self.speed, self.dt)
        self.step_index += 1

    def measure(self, target_state: np.ndarray) -> np.ndarray:
        """Noisy ``(tau, f)`` of the target from where the UAV is now (``bistatic.measure`` for one receiver)."""
        return clean_measurement(target_state, self.position, self.velocity) + self.noise_std * self.rng.standard_normal(2)

    def place(self, x: float, y: float, heading: float, step: int) -> None:
        """Stand where a previous process of this UAV was last seen: after ``step``, at (x, y), heading."""
        self.position, self.heading, self.step_index = np.array([x, y], dtype=float), float(heading), int(step)
        self.velocity = self.speed * heading_vector(self.heading)

    def skip_measurements(self, steps: int) -> None:
        """Consume the noise draws of ``steps`` unmeasured steps, so later measurements keep their draws."""
        if steps > 0:
            self.rng.standard_normal(2 * steps)


def initial_estimate(scenario, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``x0 + L n`` with ``L L^T = P0``, ``n`` from stream INITIAL_ESTIMATE; and ``P0``."""
    rng = random_streams.stream(seed, random_streams.INITIAL_ESTIMATE)
    p0 = scenario.initial_covariance
    return scenario.target_initial_state + np.linalg.cholesky(p0) @ rng.standard_normal(4), p0


class Tracker:
    """The base station's mathematics: EKF plus the centralized heading controller.

    Per step k: ``plan`` predicts ``x-_k, P-_k`` and chooses ``Psi_k`` from the
    receivers' states at k-1; ``update`` folds in ``z_k`` of the UAVs that reported
    and pass the NIS gate (``gating``: per UAV pair, ``filter.gate_probability``),
    then guards P (symmetric positive definite; repairs counted).
    """

    def __init__(self, scenario, controller: str, seed: int):
        self.scenario = scenario
        self.controller = make_controller(controller, scenario)
        self.speed = scenario.uav_speed
        self.variances = scenario.measurement_variances
        self.state, self.covariance = initial_estimate(scenario, seed)
        self.state_pred = self.cov_pred = None
        self.step_index = 0
        self.last_decision: Decision | None = None
        self.plan_seconds = 0.0
        self.gate = gating.gate_threshold(getattr(scenario, "gate_probability", 1.0))
        self.last_gated = np.zeros(0, dtype=int)   # UAVs the gate rejected in the last update
        self.last_pair_nis = np.zeros(0)           # their pair NIS, in the order of the UAVs offered
        self.gated_total = 0
        self.covariance_repairs = 0

    def plan(self, prev_positions: np.ndarray, prev_headings: np.ndarray, active=None) -> Decision:
        """Predict to step k+1 and choose its headings (planning for the UAVs ``active`` only, if given:
        the others are lost and will not measure)."""
        started = time.perf_counter()
        self.state_pred, self.cov_pred = ekf.predict(self.state, self.covariance,
                                                     self.scenario.transition, self.scenario.process_noise)
        self.last_decision = self.controller.choose(self.state_pred, self.cov_pred,
                                                    np.asarray(prev_positions, dtype=float),
                                                    np.asarray(prev_headings, dtype=float), active,
                                                    index=self.step_index + 1)
        self.plan_seconds = time.perf_counter() - started
        return self.last_decision

    def update(self, measurement: np.ndarray, positions: np.ndarray, headings: np.ndarray,
               used=None) -> ekf.Update:
        """Measurement update of step k+1 with the receivers' states at measurement time."""
        if self.state_pred is None:
            raise RuntimeError("update() before plan(): the step has no prediction")
        velocities = self.speed * heading_vector(np.asarray(headings, dtype=float))
        measurement = np.asarray(measurement, dtype=float)
        positions = np.asarray(positions, dtype=float)
        self.last_gated = np.zeros(0, dtype=int)
        if self.gate < np.inf:
            offered = np.arange(positions.shape[0]) if used is None else np.asarray(used, dtype=int)
            self.last_pair_nis = gating.pair_nis(self.state_pred, self.cov_pred, measurement, positions,
                                                 velocities, self.variances, offered)
            accepted, self.last_gated = gating.split_by_gate(offered, self.last_pair_nis, self.gate)
            if self.last_gated.size:
                used = accepted
                self.gated_total += int(self.last_gated.size)
        result = ekf.update(self.state_pred, self.cov_pred, measurement, positions, velocities,
                            self.variances, used)
        covariance, repaired = gating.guard_covariance(result.covariance)
        if repaired:
            self.covariance_repairs += 1
            result = ekf.Update(result.state, covariance, result.innovation, result.innovation_covariance,
                                result.nis, result.used)
        self.state, self.covariance = result.state, result.covariance
        self.state_pred = self.cov_pred = None
        self.step_index += 1
        return result
