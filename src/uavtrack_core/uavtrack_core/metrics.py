"""Quality of estimation: position error, Monte-Carlo RMSE, NEES and the posterior Cramer-Rao bound.

Conventions. Step 0 of a :class:`~uavtrack_core.simulation.Run` is the initial
estimate; every time average below is over steps ``1..T``. With ``e_k`` the
4-state error ``x_k - x^_k`` of a run:

* position error ``||e_k[:2]||``;
* over M runs of one controller, ``RMSE_k = sqrt(mean_m ||e_k[:2]||^2)``;
* ``NEES_k = e_k^T P_k^-1 e_k`` (4 degrees of freedom: a consistent filter averages 4);
* PCRLB along the paths flown (Tichavsky et al. 1998, linear-Gaussian dynamics):
  ``J_0 = P0^-1``, ``J_k = (Q + A J_{k-1}^-1 A^T)^-1 + H_k^T R^-1 H_k`` with ``H_k``
  evaluated at the true target state and the true receiver positions/velocities of
  step k; the bound on the position MSE is ``tr([J_k^-1]_{pos})``.

The bound is taken along the realised truth and UAV paths of each run. A controller
chooses the paths from the measurements, so for controlled runs it is the bound of
the paths flown, not a strict bound over the closed loop; an efficient filter's
RMSE sits at it within Monte-Carlo error (osa: RMSE / bound = 0.997, bootstrap sd 0.007 over
50 seeds x 900 steps), and the filter's own ``tr P_pos`` tracks it (tests/core/test_ekf.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import bistatic
from .scenario import load_scenario
from .uav import heading_vector


def _scenario(scenario):
    if scenario is None:
        scenario = load_scenario()
    return scenario


def position_errors(run) -> np.ndarray:
    """``||(x, y) - (x^, y^)||`` per step, shape (T+1,)."""
    return np.hypot(run.truth[:, 0] - run.estimate[:, 0], run.truth[:, 1] - run.estimate[:, 1])


def nees(run) -> np.ndarray:
    """``e_k^T P_k^-1 e_k`` per step, shape (T+1,) (NaN where P is not available)."""
    err = run.truth - run.estimate
    out = np.full(err.shape[0], np.nan)
    ok = np.all(np.isfinite(run.covariance), axis=(1, 2)) & np.all(np.isfinite(err), axis=1)
    if np.any(ok):
        sol = np.linalg.solve(run.covariance[ok], err[ok][..., None])[..., 0]
        out[ok] = np.einsum("ki,ki->k", err[ok], sol)
    return out


def receiver_velocities(run, speed: float) -> np.ndarray:
    """Velocity each UAV held during step k: ``V (cos psi_k, sin psi_k)``, shape (T+1, N, 2)."""
    return speed * heading_vector(run.uav_headings)


def pcrlb(run, scenario=None) -> np.ndarray:
    """Posterior CRLB of the position along ``run``'s truth and UAV paths: ``tr([J_k^-1]_pos)`` per step (T+1,).

    ``scenario`` supplies A, Q, R, P0 and V (default: the paper scenario). A UAV whose
    position is unknown at a step (NaN: it was down) adds no information there.
    """
    return pcrlb_many(run.truth[None], run.uav_positions[None], run.uav_headings[None], scenario)[0]


def pcrlb_many(truth: np.ndarray, uav_positions: np.ndarray, uav_headings: np.ndarray, scenario=None) -> np.ndarray:
    """``pcrlb`` of S runs at once: truth (S, T+1, 4), UAV positions (S, T+1, N, 2), headings (S, T+1, N); (S, T+1).

    One recursion over k for the whole stack (per-slice inverses: each run's numbers do not depend on S).
    """
    sc = _scenario(scenario)
    a, q = sc.transition, sc.process_noise
    w = 1.0 / sc.measurement_variances
    runs, steps = truth.shape[0], truth.shape[1] - 1
    vel = sc.uav_speed * heading_vector(uav_headings)
    # H_k^T R^-1 H_k of every step of every run at once
    h = bistatic.jacobian_batch(truth.reshape(-1, 4), uav_positions.reshape((-1,) + uav_positions.shape[2:]),
                                vel.reshape((-1,) + vel.shape[2:]))
    h = np.where(np.isfinite(h).all(axis=-1, keepdims=True), h, 0.0)
    info = np.einsum("kai,a,kaj->kij", h, w, h).reshape(runs, steps + 1, 4, 4)
    out = np.empty((runs, steps + 1))
    j_inv = np.broadcast_to(sc.initial_covariance, (runs, 4, 4)).copy()   # J_0^-1 = P0
    out[:, 0] = j_inv[:, 0, 0] + j_inv[:, 1, 1]
    a_t = a.T
    inv = np.linalg.inv
    for k in range(1, steps + 1):
        j = inv(a @ j_inv @ a_t + q) + info[:, k]    # (Q + A J_{k-1}^-1 A^T)^-1 + H^T R^-1 H
        j_inv = inv(j)
        j_inv = 0.5 * (j_inv + np.swapaxes(j_inv, 1, 2))
        out[:, k] = j_inv[:, 0, 0] + j_inv[:, 1, 1]
    return out


def diverged(run, threshold: float | None = None, scenario=None) -> bool:
    """Final position error above ``threshold`` (default ``scenario.divergence_threshold``, 1 km)."""
    if threshold is None:
        threshold = _scenario(scenario).divergence_threshold
    final = position_errors(run)[-1]
    return bool(not np.isfinite(final) or final > threshold)


def run_summary(run, scenario=None) -> dict:
    """One run's figures.

    ``position_rmse = sqrt(mean_{k=1..T} ||e_k[:2]||^2)``, ``final_position_error``,
    ``nees_mean`` (mean over steps 1..T), ``pcrlb_mean = mean_{k=1..T} sqrt(tr([J_k^-1]_pos))``,
    ``diverged``, ``step_ms_median`` / ``step_ms_p99`` (base compute per step).
    """
    sc = _scenario(scenario)
    err = position_errors(run)[1:]
    bound = pcrlb(run, sc)[1:]
    step_ms = 1e3 * run.step_seconds[1:]
    step_ms = step_ms[np.isfinite(step_ms)]
    return {
        "controller": run.controller,
        "seed": int(run.seed),
        "steps": int(run.truth.shape[0] - 1),
        "position_rmse": float(np.sqrt(np.mean(err ** 2))),
        "final_position_error": float(err[-1]) if err.size else float("nan"),
        "nees_mean": float(np.nanmean(nees(run)[1:])),
        "pcrlb_mean": float(np.mean(np.sqrt(bound))),
        "diverged": diverged(run, sc.divergence_threshold),
        "step_ms_median": float(np.median(step_ms)) if step_ms.size else float("nan"),
        "step_ms_p99": float(np.percentile(step_ms, 99)) if step_ms.size else float("nan"),
    }


@dataclass
class RunMetrics:
    """The per-step arrays of one run that Monte-Carlo statistics need (small, picklable)."""

    controller: str
    seed: int
    squared_error: np.ndarray    # ||e_k[:2]||^2, (T+1,)
    nees: np.ndarray             # (T+1,)
    pcrlb: np.ndarray            # tr([J_k^-1]_pos), (T+1,)
    step_seconds: np.ndarray     # (T+1,)
    final_error: float
    diverged: bool


def run_metrics(run, scenario=None) -> RunMetrics:
    """Reduce a Run to :class:`RunMetrics`."""
    sc = _scenario(scenario)
    err = position_errors(run)
    return RunMetrics(run.controller, int(run.seed), err ** 2, nees(run), pcrlb(run, sc),
                      np.asarray(run.step_seconds, dtype=float), float(err[-1]),
                      diverged(run, sc.divergence_threshold))


def rmse_per_step(runs) -> np.ndarray:
    """``RMSE_k = sqrt(mean over runs of ||e_k[:2]||^2)``, shape (T+1,). Accepts Runs or RunMetrics."""
    sq = np.stack([r.squared_error if isinstance(r, RunMetrics) else position_errors(r) ** 2 for r in runs])
    return np.sqrt(np.mean(sq, axis=0))


def summarize_runs(runs, scenario=None, final_window: int = 100) -> dict:
    """Monte-Carlo figures of one controller's runs (Runs or RunMetrics, same length T).

    * ``rmse_mean``: mean over k = 1..T of ``RMSE_k``; ``final100_rmse``: RMSE over the
      last ``final_window`` steps, ``sqrt(mean over runs and those steps of ||e||^2)``;
    * ``nees_mean``: mean over runs and steps 1..T of NEES_k;
    * ``pcrlb_mean``: mean over k = 1..T of ``sqrt(mean over runs of tr([J_k^-1]_pos))``;
    * ``diverged_fraction``: share of runs whose final error exceeds the threshold;
    * ``step_ms_median`` / ``step_ms_p99``: base compute per step over all runs' steps;
    * ``rmse``, ``pcrlb``: the per-step curves (steps 0..T) for plotting.
    """
    sc = _scenario(scenario) if runs and not isinstance(runs[0], RunMetrics) else scenario
    metrics = [r if isinstance(r, RunMetrics) else run_metrics(r, sc) for r in runs]
    if not metrics:
        raise ValueError("summarize_runs needs at least one run")
    sq = np.stack([m.squared_error for m in metrics])
    rmse = np.sqrt(np.mean(sq, axis=0))
    bound = np.sqrt(np.mean(np.stack([m.pcrlb for m in metrics]), axis=0))
    nees_all = np.stack([m.nees for m in metrics])[:, 1:]
    step_ms = 1e3 * np.concatenate([m.step_seconds[1:] for m in metrics])
    step_ms = step_ms[np.isfinite(step_ms)]
    window = min(final_window, sq.shape[1] - 1)
    return {
        "runs": len(metrics),
        "steps": int(sq.shape[1] - 1),
        "rmse_mean": float(np.mean(rmse[1:])),
        "nees_mean": float(np.nanmean(nees_all)),
        "pcrlb_mean": float(np.mean(bound[1:])),
        "rmse_over_pcrlb": float(np.mean(rmse[1:]) / np.mean(bound[1:])),
        "diverged_fraction": float(np.mean([m.diverged for m in metrics])),
        "final100_rmse": float(np.sqrt(np.mean(sq[:, -window:]))),
        "final_error_median": float(np.median([m.final_error for m in metrics])),
        "step_ms_median": float(np.median(step_ms)) if step_ms.size else math.nan,
        "step_ms_p99": float(np.percentile(step_ms, 99)) if step_ms.size else math.nan,
        "rmse": rmse,
        "pcrlb": bound,
    }
