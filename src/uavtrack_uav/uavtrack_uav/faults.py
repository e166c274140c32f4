"""Fault injection of a UAV node (ROS-free), from its own stream FAULTS (index i).

Every step draws exactly five uniforms, whatever happens, so the fault stream
of step k is fixed by the seed (and a respawned node skips ``5 R`` draws to
resume at step R); the measurement-noise stream is never touched. In order:

* ``dropout`` (u0 < ``faults.dropout_probability``): the measurement is not published;
* ``nan`` (u1 < ``faults.nan_probability``): tau and f are published as NaN;
* ``outlier`` (u2 < ``faults.outlier_probability``): tau += +-s sigma_tau, f += +-s sigma_f,
  s = ``faults.outlier_sigmas``, the signs from u3 and u4;
* ``faults.delay_bias`` / ``faults.doppler_bias`` are added to every published value.

The first of dropout, nan, outlier that fires is the step's fault. Many targets: the same draws and rules
apply to the step's echo list as a whole (``apply_echoes``).
"""

from __future__ import annotations

import math

from uavtrack_core import random_streams

DRAWS_PER_STEP = 5
KINDS = ("dropout", "nan", "outlier")


class FaultInjector:
    def __init__(self, faults: dict, noise_std, seed: int, index: int):
        self.p_drop = float(faults.get("dropout_probability", 0.0))
        self.p_nan = float(faults.get("nan_probability", 0.0))
        self.p_out = float(faults.get("outlier_probability", 0.0))
        self.sigmas = float(faults.get("outlier_sigmas", 0.0))
        self.bias = (float(faults.get("delay_bias", 0.0)), float(faults.get("doppler_bias", 0.0)))
        self.std = (float(noise_std[0]), float(noise_std[1]))
        self.rng = random_streams.stream(seed, random_streams.FAULTS, index)
        self.counts = {kind: 0 for kind in KINDS}

    @property
    def active(self) -> bool:
        return bool(self.p_drop or self.p_nan or self.p_out or self.bias[0] or self.bias[1])

    def skip(self, steps: int) -> None:
        """Consume the draws of ``steps`` steps (a respawned node resuming after them)."""
        if steps > 0:
            self.rng.random(DRAWS_PER_STEP * steps)

    def _draw(self) -> tuple[str | None, float, float]:
        """This step's fault kind (counted) and its outlier shift of tau and f (0 unless an outlier)."""
        u = self.rng.random(DRAWS_PER_STEP)
        kind, shift = None, (0.0, 0.0)
        if u[0] < self.p_drop:
            kind = "dropout"
        elif u[1] < self.p_nan:
            kind = "nan"
        elif u[2] < self.p_out:
            kind = "outlier"
            shift = (math.copysign(self.sigmas * self.std[0], u[3] - 0.5),
                     math.copysign(self.sigmas * self.std[1], u[4] - 0.5))
        if kind is not None:
            self.counts[kind] += 1
        return kind, *shift

    def apply(self, tau: float, doppler: float) -> tuple[float, float, str | None]:
        """``(tau, f, kind)`` to publish this step; kind ``"dropout"`` means publish nothing."""
        kind, d_tau, d_f = self._draw()
        if kind == "nan":
            tau, doppler = math.nan, math.nan
        return tau + d_tau + self.bias[0], doppler + d_f + self.bias[1], kind

    def apply_echoes(self, values):
        """Many targets: ``(echoes, kind)`` to publish this step, by the same draws and rules as ``apply``
        applied to the step's echo list ((E, 2): tau, f): None for a dropout (nothing published); one NaN
        echo for ``nan`` (the base drops the list whole); an outlier shifts every echo by the same +-s sigma;
        the biases are added to every echo."""
        import numpy as np

        kind, d_tau, d_f = self._draw()
        if kind == "dropout":
            return None, kind
        if kind == "nan":
            return np.full((1, 2), math.nan), kind
        if kind is None and not (self.bias[0] or self.bias[1]):
            return values, None                      # untouched: a fault-free run's echoes exactly
        echoes = np.array(values, dtype=float).reshape(-1, 2)
        echoes += (d_tau + self.bias[0], d_f + self.bias[1])
        return echoes, kind


def planned_faults(faults: dict, noise_std, seed: int, index: int, steps: int) -> dict[int, str]:
    """step -> kind of every fault UAV ``index`` injects in steps 1..steps (what a test expects)."""
    injector = FaultInjector(faults, noise_std, seed, index)
    plan = {}
    for k in range(1, steps + 1):
        _, _, kind = injector.apply(0.0, 0.0)
        if kind is not None:
            plan[k] = kind
    return plan
