"""A UAV's echoes of one step: an unordered list of ``(tau, f)`` with no target identity.

Per present target, in id order: the clean ``(tau, f)`` plus noise ``N(0, diag(s_tau^2, s_f^2))`` (stream
MEASUREMENT, index i: two draws per present target, whether detected or not, so a miss leaves the other
draws alone); detected with probability ``Pd``. Then ``Poisson(clutter_rate)`` false echoes uniform over the
clutter window, and the list shuffled (stream DETECTION, index i). With one target, ``Pd = 1`` and no
clutter, the one echo is ``UavAgent.measure``'s number for number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import random_streams
from ..agents import clean_measurement

CLUTTER = -1   #: the origin of a false echo


@dataclass(frozen=True)
class Echoes:
    """One UAV's echoes of a step: ``values`` (E, 2) ``[tau, f]``; ``origins`` (E,), the target id or
    ``CLUTTER`` (known to the simulation only: the base never sees it)."""

    values: np.ndarray
    origins: np.ndarray

    def __len__(self) -> int:
        return int(self.values.shape[0])


class EchoSensor:
    """UAV ``index``'s receiver of echoes (its noise and detection streams)."""

    def __init__(self, scenario, index: int, seed: int):
        t = scenario.targets
        self.detection_probability = t.detection_probability
        self.clutter_rate = t.clutter_rate
        self.low = np.array([t.clutter_delay_window[0], t.clutter_doppler_window[0]])
        self.span = np.array([np.ptp(t.clutter_delay_window), np.ptp(t.clutter_doppler_window)])
        self.noise_std = np.sqrt([scenario.delay_variance, scenario.doppler_variance])
        self.noise = random_streams.stream(seed, random_streams.MEASUREMENT, index)
        self.detection = random_streams.stream(seed, random_streams.DETECTION, index)

    def measure(self, position, velocity, target_ids, target_states) -> Echoes:
        """The echoes from a receiver at ``position`` moving at ``velocity`` of the present targets."""
        values, origins = [], []
        for j, state in zip(np.asarray(target_ids).tolist(), np.asarray(target_states, dtype=float)):
            echo = clean_measurement(state, position, velocity) + self.noise_std * self.noise.standard_normal(2)
            if self.detection_probability >= 1.0 or self.detection.random() < self.detection_probability:
                values.append(echo)
                origins.append(j)
        count = int(self.detection.poisson(self.clutter_rate)) if self.clutter_rate > 0.0 else 0
        clutter = self.low + self.span * self.detection.random((count, 2))
        values = np.vstack([np.reshape(values, (-1, 2)), clutter])
        origins = np.concatenate([np.asarray(origins, dtype=int), np.full(count, CLUTTER, dtype=int)])
        if values.shape[0] > 1:
            order = self.detection.permutation(values.shape[0])
            values, origins = values[order], origins[order]
        return Echoes(values, origins)

    def skip(self, present: int) -> None:
        """Consume the noise draws of a step whose echoes are not wanted (``present`` targets)."""
        self.noise.standard_normal(2 * present)
