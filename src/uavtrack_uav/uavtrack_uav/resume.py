"""A respawned UAV node's ``resume_*`` parameters: where its previous process was last seen.

run_system's supervisor writes them (``run.supervision.resume_parameters``) from the UAV's last odometry:
``resume_step`` R (0: a fresh start) and ``resume_x``, ``resume_y``, ``resume_heading``, its state after
step R. The node that flies for a base station and a decentralized team's member both read them.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, ParameterType

from uavtrack_core.scenario import ScenarioError
from uavtrack_msgs_py.parameters import declare_checked

RESUME_PARAMETERS = ("resume_step", "resume_x", "resume_y", "resume_heading")


def declare_resume(node, steps: int):
    """``(R, x, y, heading)`` from ``node``'s resume_* parameters, or None (R = 0: a fresh start);
    ScenarioError naming a non-finite state when R > 0."""
    step = declare_checked(node, "resume_step", 0, ParameterDescriptor(
        name="resume_step", read_only=True, additional_constraints=f"integer in [0, {steps}]",
        description="respawn: the last step this UAV flew before it died (0: a fresh start)",
        integer_range=[IntegerRange(from_value=0, to_value=steps, step=1)]))
    values = []
    for name in RESUME_PARAMETERS[1:]:
        values.append(declare_checked(node, name, float("nan"), ParameterDescriptor(
            name=name, type=ParameterType.PARAMETER_DOUBLE, read_only=True,
            additional_constraints="finite double, required when resume_step > 0",
            description="respawn: the UAV's state after resume_step (its last published odometry)")))
    if step == 0:
        return None
    for name, value in zip(RESUME_PARAMETERS[1:], values):
        if not math.isfinite(value):
            raise ScenarioError(f"parameter '{name}' must be a finite double when resume_step > 0, got {value}", name)
    return (step, *values)
