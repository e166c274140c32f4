"""Independent random streams spawned from one seed.

Stream ``(kind, index)`` is ``SeedSequence(seed, spawn_key=(kind, index))``, the
same child ``SeedSequence(seed).spawn`` would give, so each process (the sim,
every UAV node, the base) can build its own stream from the seed alone.
"""

from __future__ import annotations

import numpy as np

TRUTH = 0              #: target process noise
INITIAL_ESTIMATE = 1   #: error of the filter's initial estimate
MEASUREMENT = 2        #: UAV i's measurement noise (index i)
FAULTS = 3             #: UAV i's injected faults (index i), apart so faults leave the noise unchanged
DETECTION = 4          #: UAV i's missed echoes, false echoes and the order of its echoes (index i)
LINKS = 5              #: UAV i's incoming peer links lost in the decentralized team (index i)


def stream(seed: int, kind: int, index: int = 0) -> np.random.Generator:
    """The generator of stream ``(kind, index)`` under ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(kind, index))))
