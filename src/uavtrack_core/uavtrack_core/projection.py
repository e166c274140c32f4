"""The box ``[-C, C]`` of the turn offsets that the projected gradient searches move in.

Both searches (``controllers.projected_gradient`` over the one-step offsets, ``receding`` over
the horizon's turns) step along ``-grad J`` and project back onto the box; an offset at a limit
whose descent direction points out of the box stays there.
"""

from __future__ import annotations

import numpy as np

#: Armijo's sufficient decrease: a step is accepted when ``J(trial) <= J - ARMIJO * grad . (delta - trial)``
ARMIJO = 1e-4


def held_at_limit(delta: np.ndarray, grad: np.ndarray, c: float) -> np.ndarray:
    """The offsets at a turn limit whose descent direction ``-grad`` points out of the box ``[-C, C]``:
    the projection holds them, so they must not set the step of the others."""
    return ((delta >= c) & (grad < 0.0)) | ((delta <= -c) & (grad > 0.0))
