"""The targets' truth: M perturbed constant-velocity targets, each present from its appear step to its
disappear step (stream TRUTH, index j for target j: target 0 draws what the single target draws)."""

from __future__ import annotations

import numpy as np

from .. import random_streams
from ..target import propagate_truth


class TargetsTruth:
    """Target j rests at its initial state until ``appear_step``, then moves ``x+ = A x + L w`` each step
    while present (``L L^T = Q_j``; no draws while absent)."""

    def __init__(self, scenario, seed: int):
        self.targets = scenario.targets
        self.transition = scenario.transition
        self.factors = [np.linalg.cholesky(np.diag(q)) if np.any(q) else np.zeros((4, 4))
                        for q in self.targets.process_noise_diag]
        self.rngs = [random_streams.stream(seed, random_streams.TRUTH, j) for j in range(self.targets.count)]
        self.states = np.array(self.targets.initial_states, dtype=float)
        self.step_index = 0

    @property
    def alive(self) -> np.ndarray:
        """Indices (ids) of the targets present now."""
        return self.targets.alive(self.step_index)

    def step(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance one step; the ids (n,) and states (n, 4) of the targets present at the new step."""
        self.step_index += 1
        for j in self.targets.alive(self.step_index).tolist():
            if self.step_index > self.targets.appear_step[j]:
                self.states[j] = propagate_truth(self.states[j], self.transition, self.factors[j], self.rngs[j])
        ids = self.alive
        return ids, self.states[ids].copy()
