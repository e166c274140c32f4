"""Heading objectives of one control step and their analytic gradients.

At step k the base holds ``x-_k, P-_k`` and the receivers' previous positions;
candidate headings ``Psi`` put receiver i at ``p_i(psi_i) = p_i,k-1 + V dt c(psi_i)``
moving at ``V c(psi_i)``; ``H(Psi)`` is the Jacobian there, at ``x-_k``. With
``W = R^-1`` (diagonal):

* OSA (paper eq. 19-20): ``J = tr(A B^-1 A^T) + tr Q``, ``B = P-^-1 + H^T W H``;
  ``dJ/dpsi_i = -tr(M dB_i) = -2 sum((W H M) o dH_i)``, ``M = B^-1 A^T A B^-1``.
* MEM (paper eq. 30), as a cost to minimise: ``J = -log det(H P- H^T + R)``;
  ``dJ/dpsi_i = -2 sum((S^-1 H P-) o dH_i)``.

``dH_i`` is non-zero only in rows i (delay) and N+i (Doppler).
"""

from __future__ import annotations

import numpy as np

from . import bistatic
from .uav import candidate_receivers


class StepProblem:
    """The objective of one step as a function of the N headings."""

    kind = ""

    def __init__(self, state_pred, cov_pred, prev_positions, speed, dt, measurement_variances,
                 transition, process_noise):
        self.state = state_pred
        self.cov = cov_pred
        self.prev_positions = prev_positions
        self.speed = speed
        self.dt = dt
        self.weights = 1.0 / measurement_variances
        self.variances = measurement_variances
        self.transition = transition
        self.q_trace = float(np.trace(process_noise))
        self.n = prev_positions.shape[0]

    def _receivers(self, headings):
        return candidate_receivers(self.prev_positions, headings, self.speed, self.dt)

    def _jacobian(self, headings):
        pos, vel, dpos, dvel = self._receivers(headings)
        return bistatic.jacobian(self.state, pos, vel), (pos, vel, dpos, dvel)

    def _contract(self, g, headings_geometry):
        """sum((G) o dH_i) for every i, G of shape (2N, 4)."""
        pos, vel, dpos, dvel = headings_geometry
        d_delay, d_doppler = bistatic.jacobian_heading_derivative(self.state, pos, vel, dpos, dvel)
        n = self.n
        return np.einsum("ij,ij->i", g[:n], d_delay) + np.einsum("ij,ij->i", g[n:], d_doppler)

    def cost(self, headings: np.ndarray) -> np.ndarray:
        """Costs of candidate heading sets ``headings`` (..., N)."""
        raise NotImplementedError

    def cost_and_gradient(self, headings: np.ndarray) -> tuple[float, np.ndarray]:
        raise NotImplementedError


class OneStepAheadProblem(StepProblem):
    """OSA: minimise tr(P-_{k+1})."""

    kind = "osa"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.info_pred = np.linalg.inv(self.cov)
        self.info_pred = 0.5 * (self.info_pred + self.info_pred.T)
        self.ata = self.transition.T @ self.transition

    def _information(self, big_h):
        return self.info_pred + np.einsum("...ai,a,...aj->...ij", big_h, self.weights, big_h)

    def cost(self, headings):
        big_h, _ = self._jacobian(np.asarray(headings, dtype=float))
        b_inv = np.linalg.inv(self._information(big_h))
        # tr(A B^-1 A^T) = sum(B^-1 o A^T A)
        return np.einsum("...ij,ij->...", b_inv, self.ata) + self.q_trace

    def cost_and_gradient(self, headings):
        big_h, geometry = self._jacobian(headings)
        b_inv = np.linalg.inv(self._information(big_h))
        cost = float(np.sum(b_inv * self.ata)) + self.q_trace
        m = b_inv @ self.ata @ b_inv
        g = self.weights[:, None] * (big_h @ m)
        return cost, -2.0 * self._contract(g, geometry)


class EntropyProblem(StepProblem):
    """MEM: maximise log det(H P- H^T + R), i.e. minimise its negative."""

    kind = "mem"

    def _innovation_cov(self, big_h):
        s = big_h @ self.cov @ np.swapaxes(big_h, -1, -2)
        idx = np.arange(2 * self.n)
        s[..., idx, idx] += self.variances
        return s

    def cost(self, headings):
        big_h, _ = self._jacobian(np.asarray(headings, dtype=float))
        sign, logdet = np.linalg.slogdet(self._innovation_cov(big_h))
        return -logdet

    def cost_and_gradient(self, headings):
        big_h, geometry = self._jacobian(headings)
        s = self._innovation_cov(big_h)
        sign, logdet = np.linalg.slogdet(s)
        g = np.linalg.solve(s, big_h @ self.cov)
        return float(-logdet), -2.0 * self._contract(g, geometry)


PROBLEMS = {"osa": OneStepAheadProblem, "mem": EntropyProblem}
