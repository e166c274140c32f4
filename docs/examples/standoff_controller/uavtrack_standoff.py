"""An example heading controller outside uavtrack: every UAV circles the predicted target at a standoff radius.

Not an optimiser, just geometry: UAV i steers towards the predicted target and, as it closes
to ``RADIUS``, turns onto the circle about it (counter-clockwise for even i, clockwise for odd
i, so two UAVs look from different sides). It shows the interface of
``uavtrack_core.controller_api``: built once with the model, ``plan(step)`` returns one heading
per UAV; uavtrack clamps each heading to the turn limit before it is flown and records it.

Use it with ``--controller uavtrack_standoff:StandoffController`` (this folder on PYTHONPATH), or
install this folder (``pip install docs/examples/standoff_controller``) and use the entry point
name ``--controller standoff``.
"""

from __future__ import annotations

import numpy as np

from uavtrack_core.controller_api import ControlModel, ControlStep, HeadingController

RADIUS = 600.0   # standoff radius about the predicted target [m]


class StandoffController(HeadingController):
    def __init__(self, model: ControlModel):
        super().__init__(model)
        self.turn_side = np.where(np.arange(model.n_uavs) % 2 == 0, 1.0, -1.0)

    def plan(self, step: ControlStep) -> np.ndarray:
        target = step.state[:2] + step.state[2:] * self.model.dt      # where the target will be after the step
        to_target = target - step.positions                          # (N, 2)
        distance = np.hypot(to_target[:, 0], to_target[:, 1])
        bearing = np.arctan2(to_target[:, 1], to_target[:, 0])
        # far away: head in; at RADIUS: fly tangent (90 degrees off the bearing)
        offset = 0.5 * np.pi * np.minimum(1.0, RADIUS / np.maximum(distance, 1e-9))
        return bearing - self.turn_side * offset
