"""Filter divergence from the NIS over a window (ROS-free).

Over the last W closed steps (``filter.nis_window``) the NIS sum of a consistent
filter is chi-square with the summed dof (2 per UAV used). The filter is
*diverging* while the window is full and its sum exceeds that distribution's
``filter.divergence_probability`` quantile, 2 P^-1(dof / 2, p) (P: the regularised lower incomplete
gamma function). Steps with no measurement (dof 0)
add nothing.
"""

from __future__ import annotations

from collections import deque


class NisWindow:
    def __init__(self, window: int, probability: float):
        # chi2.ppf(p, dof) is 2 gammaincinv(dof / 2, p), bit for bit (scipy 1.17); scipy.special rather
        # than scipy.stats for start-up time: 0.3 s of the base's start-up against 1.3 s
        from scipy.special import gammaincinv

        self._gammaincinv = gammaincinv
        self._thresholds: dict[int, float] = {}     # dof -> quantile (dof takes few values)
        self.window, self.probability = int(window), float(probability)
        self.entries: deque[tuple[float, int]] = deque(maxlen=self.window)

    def push(self, nis: float, dof: int) -> None:
        self.entries.append((float(nis), int(dof)))

    @property
    def total(self) -> float:
        return sum(n for n, _ in self.entries)

    @property
    def dof(self) -> int:
        return sum(d for _, d in self.entries)

    @property
    def mean_normalised(self) -> float:
        """Windowed NIS sum over its dof (about 1 when consistent; 0 with no dof)."""
        return self.total / self.dof if self.dof else 0.0

    def threshold(self) -> float:
        dof = self.dof
        if not dof:
            return float("inf")
        if dof not in self._thresholds:
            self._thresholds[dof] = 2.0 * float(self._gammaincinv(dof / 2.0, self.probability))
        return self._thresholds[dof]

    def diverging(self) -> bool:
        return len(self.entries) == self.window and self.dof > 0 and self.total > self.threshold()
