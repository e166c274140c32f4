"""The report's PNGs of one grid point (matplotlib's Agg backend through ``uavtrack_core.plots``).

* ``rmse_figure``: RMSE against time per controller with its 95% band over the seeds (bootstrap), and each controller's
  PCRLB ``sqrt(mean_s tr([J_k^-1]_pos))`` dotted in its colour (log scale);
* ``gospa_figure`` (a point with many targets): GOSPA against time per controller with its 95% band;
* ``nees_figure``: the mean NEES over the seeds against time per controller, with the chi-square 95% bounds
  of a consistent filter (``statistics.nees_bounds``) and the expected value 4.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavtrack_core.plots import _pyplot, _save

from .statistics import nees_bounds, rmse_band


def rmse_figure(curves: dict, dt: float, title: str, path: Path) -> Path:
    """``curves``: controller -> {"squared_error": (S, T+1), "pcrlb": (S, T+1)}."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    for controller, c in curves.items():
        rmse, low, high = rmse_band(c["squared_error"])
        t = dt * np.arange(rmse.size)
        line, = ax.semilogy(t[1:], rmse[1:], lw=1.2, label=f"{controller} RMSE ({c['squared_error'].shape[0]} seeds)")
        ax.fill_between(t[1:], low[1:], high[1:], color=line.get_color(), alpha=0.2, lw=0)
        ax.semilogy(t[1:], np.sqrt(c["pcrlb"].mean(axis=0))[1:], ls=":", lw=1.2, color=line.get_color(),
                    label=f"{controller} PCRLB")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position RMSE [m]")
    ax.set_title(f"position RMSE (95% band over seeds) and PCRLB: {title}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    return _save(fig, path)


def nees_figure(curves: dict, dt: float, title: str, path: Path) -> Path:
    """``curves``: controller -> {"nees": (S, T+1)}; the bounds are those of the fewest seeds among them."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    seeds = min(c["nees"].shape[0] for c in curves.values())
    for controller, c in curves.items():
        mean = np.nanmean(c["nees"], axis=0)
        t = dt * np.arange(mean.size)
        ax.semilogy(t[1:], mean[1:], lw=1.0, label=f"{controller} mean NEES")
    low, high = nees_bounds(seeds)
    ax.axhline(4.0, color="k", lw=0.8, label="4 (consistent)")
    ax.axhspan(low, high, color="k", alpha=0.1, label=f"chi-square 95% bounds, {seeds} seeds [{low:.2f}, {high:.2f}]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NEES (4 states)")
    ax.set_title(f"mean NEES over seeds: {title}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, path)


def gospa_figure(curves: dict, dt: float, title: str, path: Path) -> Path:
    """``curves``: controller -> (S, T+1) GOSPA per step (NaN at step 0); the mean over the seeds with its 95%
    band (bootstrap over seeds, as the RMSE's), log scale."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    for controller, g in curves.items():
        mean, low, high = rmse_band(np.square(g))
        t = dt * np.arange(mean.size)
        line, = ax.semilogy(t[1:], mean[1:], lw=1.2, label=f"{controller} GOSPA ({g.shape[0]} seeds)")
        ax.fill_between(t[1:], low[1:], high[1:], color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("GOSPA [m] (root mean square over seeds)")
    ax.set_title(f"GOSPA (95% band over seeds): {title}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, path)
