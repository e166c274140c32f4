"""Which measurements the base station lets through its boundary (ROS-free).

A measurement ``(tau, f)`` of UAV i stamped step k is dropped, with a reason, when

* ``malformed`` (odometry too): its bytes are not a serialized message of the topic's type
  (``cdr.CdrError``: a publisher of raw bytes can send anything);
* ``nonfinite``: tau or f is NaN or infinite;
* ``frame``: its header.frame_id is not the UAV's body frame ``uavN/base_link``;
* ``past``: k is before the step being collected (that step was closed without it);
* ``future``: k is after the collected step plus ``system.future_steps``;
* ``range`` (checked at close, once the receiver's position p_i at k is known):
  ``tau < |p_i| - RANGE_SIGMAS s_tau`` (the triangle inequality gives
  ``tau = r0 + ri >= |p_i|``), or ``|f| > 2 v_max + V + RANGE_SIGMAS s_f``
  (each of the two range rates is bounded by the relative speed: ``|f| <= |v| + |v - u|``,
  with ``v_max`` at step k the larger of ``measurement.max_target_speed`` and the speed the
  scenario's perturbed target exceeds with probability below 1e-15, ``target.speed_bound``:
  its random-walk velocity has no hard bound, and an honest echo must never be dropped). The
  ``RANGE_SIGMAS`` slack keeps honest noise inside the bounds.

Dropped measurements never reach the EKF; outliers that pass are left to the NIS gate.
"""

from __future__ import annotations

import math

from uavtrack_core.target import speed_bound

REASONS = ("malformed", "nonfinite", "frame", "past", "future", "range")
RANGE_SIGMAS = 6.0


def check_arrival(tau: float, doppler: float, frame_id: str, step: int, expected_frame: str,
                  collecting_step: int, future_steps: int) -> str | None:
    """The reason to drop a measurement as it arrives, or None to keep it."""
    if not (math.isfinite(tau) and math.isfinite(doppler)):
        return "nonfinite"
    if frame_id != expected_frame:
        return "frame"
    if step < collecting_step:
        return "past"
    if step > collecting_step + future_steps:
        return "future"
    return None


def speed_limit(scenario, step: int) -> float:
    """``v_max`` of step ``step``: the declared speed, or what the scenario's truth can reach, if more."""
    return max(scenario.max_target_speed, speed_bound(scenario.target_initial_state[2:], scenario.process_noise_diag, step))


def doppler_bound(max_target_speed: float, uav_speed: float) -> float:
    """``2 v_max + V``: the largest |f| a target no faster than v_max can produce."""
    return 2.0 * max_target_speed + uav_speed


def check_range(tau: float, doppler: float, receiver_position, delay_std: float, doppler_std: float,
                max_target_speed: float, uav_speed: float) -> str | None:
    """``"range"`` if ``(tau, f)`` is physically impossible from ``receiver_position``, else None."""
    px, py = float(receiver_position[0]), float(receiver_position[1])
    if tau < math.hypot(px, py) - RANGE_SIGMAS * delay_std:
        return "range"
    if abs(doppler) > doppler_bound(max_target_speed, uav_speed) + RANGE_SIGMAS * doppler_std:
        return "range"
    return None
