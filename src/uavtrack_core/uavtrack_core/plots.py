"""Headless matplotlib figures of runs (Agg backend; matplotlib is imported only when plotting).

* ``plot_run(run, out_dir)``: trajectories (target truth and estimate, UAV paths, base
  at the origin, equal axes) and the position error against time.
* ``plot_monte_carlo(summaries, out_dir)``: RMSE against time of each controller,
  with the posterior Cramer-Rao bound ``sqrt(mean over seeds of tr([J_k^-1]_pos))``.
* ``plot_team_run(run, out_dir)``: a decentralized team's truth, each UAV's estimate and path, and
  each UAV's position error against time.

PNGs are written atomically (temporary file in the same directory, then rename).
"""

from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from .metrics import position_errors


def _pyplot():
    """pyplot on the Agg backend, imported on first use: matplotlib takes about 1 s to import."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def preload_in_background():
    """Import matplotlib in a daemon thread (about 1 s), for a caller that plots after a phase of waiting;
    the plotting functions import it as usual (Python's import lock makes them wait for the thread)."""
    thread = threading.Thread(target=_pyplot, name="matplotlib-import", daemon=True)
    thread.start()
    return thread


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        import matplotlib.pyplot as plt  # loaded already: the figure is pyplot's (_pyplot)

        plt.close(fig)
    return path


def plot_trajectories(run, path) -> Path:
    """Target truth and estimate, every UAV's path, the base at the origin; equal axes; metres."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(run.truth[:, 0], run.truth[:, 1], "k-", lw=1.5, label="target (truth)")
    ax.plot(run.estimate[:, 0], run.estimate[:, 1], "r--", lw=1.0, label="target (estimate)")
    for i in range(run.uav_positions.shape[1]):
        ax.plot(run.uav_positions[:, i, 0], run.uav_positions[:, i, 1], lw=1.0, label=f"UAV {i + 1}")
        ax.plot(*run.uav_positions[0, i], "o", ms=4, color=ax.lines[-1].get_color())
    ax.plot(run.truth[0, 0], run.truth[0, 1], "ks", ms=5)
    ax.plot(0.0, 0.0, "b^", ms=9, label="base (illuminator)")
    _map_axes(ax, f"{run.controller}, seed {run.seed}, {run.steps} steps", 8)
    return _save(fig, path)


def _map_axes(ax, title: str, legend_size: int) -> None:
    """Equal axes in metres, east and north (ENU), a light grid, the title and the legend."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (east)")
    ax.set_ylabel("y [m] (north)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=legend_size)


def plot_errors(run, path) -> Path:
    """Position error ``||(x, y) - (x^, y^)||`` and the filter's own ``sqrt(tr P_pos)`` against time."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    t = run.times
    ax.semilogy(t, np.maximum(position_errors(run), 1e-3), lw=1.0, label="position error")
    sigma = np.sqrt(run.covariance[:, 0, 0] + run.covariance[:, 1, 1])
    ax.semilogy(t, sigma, lw=1.0, alpha=0.8, label="sqrt(tr P_pos) (filter)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("[m]")
    ax.set_title(f"estimation error, {run.controller}, seed {run.seed}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_run(run, out_dir, prefix: str | None = None) -> list[Path]:
    """Trajectory and error plots of one run into ``out_dir``; returns the PNG paths."""
    out_dir = Path(out_dir)
    prefix = prefix or f"{run.controller}_seed{run.seed}"
    return [plot_trajectories(run, out_dir / f"{prefix}_trajectory.png"),
            plot_errors(run, out_dir / f"{prefix}_error.png")]


def plot_monte_carlo(summaries: dict, out_dir, dt: float = 1.0, name: str = "monte_carlo_rmse.png") -> list[Path]:
    """RMSE per step of each controller (``summaries[c]["rmse"]``) with its PCRLB (``["pcrlb"]``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    for controller, s in summaries.items():
        rmse = np.asarray(s["rmse"])
        t = dt * np.arange(rmse.size)
        line, = ax.semilogy(t, rmse, lw=1.2, label=f"{controller} RMSE ({s.get('runs', '?')} runs)")
        if "pcrlb" in s:
            ax.semilogy(t, np.asarray(s["pcrlb"]), ls=":", lw=1.0, color=line.get_color(),
                        label=f"{controller} PCRLB")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position RMSE [m]")
    ax.set_title("Monte-Carlo position RMSE and posterior Cramer-Rao bound")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    return [_save(fig, Path(out_dir) / name)]


def plot_multi_trajectories(run, path, uav_positions=None) -> Path:
    """Many targets: each target's true path, each confirmed track's estimated path (by id), the UAVs'
    paths (``run.uav_positions`` unless given, (T+1, N, 2)), the base at the origin; metres."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    truths: dict = {}
    tracks: dict = {}
    for k, (ids, states, t) in enumerate(zip(run.truth_ids, run.truth_states, run.tracks)):
        for j, s in zip(np.asarray(ids).tolist(), states):
            truths.setdefault(j, []).append(s[:2])
        for j, s, confirmed in zip(t.ids.tolist(), t.states, t.confirmed.tolist()):
            if confirmed:
                tracks.setdefault(j, []).append((k, s[0], s[1]))
    for j, xy in sorted(truths.items()):
        xy = np.array(xy)
        ax.plot(xy[:, 0], xy[:, 1], "k-", lw=1.5, label="targets (truth)" if j == min(truths) else None)
        ax.plot(*xy[0], "ks", ms=5)
        ax.annotate(f"target {j}", xy[0], fontsize=7)
    for j, points in sorted(tracks.items()):
        p = np.array(points)
        ax.plot(p[:, 1], p[:, 2], "--", lw=1.0, label=f"track {j}")
    positions = np.asarray(run.uav_positions if uav_positions is None else uav_positions, dtype=float)
    for i in range(positions.shape[1] if positions.ndim == 3 else 0):
        ax.plot(positions[:, i, 0], positions[:, i, 1], lw=0.8, alpha=0.7, label=f"UAV {i + 1}")
    ax.plot(0.0, 0.0, "b^", ms=9, label="base (illuminator)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (east)")
    ax.set_ylabel("y [m] (north)")
    ax.set_title(f"{run.controller}, seed {run.seed}, {run.steps} steps, {len(truths)} targets")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    return _save(fig, path)


def plot_gospa(series: dict, path, dt: float = 1.0, title: str = "GOSPA") -> Path:
    """GOSPA per step of each label (``series[label]``: (runs, T) or (T,)): the mean over runs, with the
    known-association bank's if a label ends in ``(known association)``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5))
    for label, values in series.items():
        values = np.atleast_2d(np.asarray(values, dtype=float))
        t = dt * np.arange(1, values.shape[1] + 1)
        ax.semilogy(t, np.maximum(values.mean(axis=0), 1e-3), lw=1.0,
                    ls=":" if label.endswith("(known association)") else "-", label=f"{label} ({values.shape[0]} runs)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("GOSPA [m]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, path)


def plot_multi_run(run, out_dir, prefix: str | None = None, uav_positions=None, cutoff: float = 100.0,
                   order: float = 2.0) -> list[Path]:
    """Trajectory and GOSPA (cut-off, order: the scenario's ``metrics.ospa_*``) plots of one run of many
    targets into ``out_dir``; the PNG paths."""
    from .multitarget.ospa import gospa_series

    out_dir = Path(out_dir)
    prefix = prefix or f"{run.controller}_seed{run.seed}"
    gospa = gospa_series([s[:, :2] for s in run.truth_states[1:]], [run.confirmed_xy(k) for k in
                                                                    range(1, run.steps + 1)], cutoff, order)
    return [plot_multi_trajectories(run, out_dir / f"{prefix}_trajectory.png", uav_positions),
            plot_gospa({run.controller: gospa}, out_dir / f"{prefix}_gospa.png", run.dt,
                       f"GOSPA (c = {cutoff:g} m, p = {order:g}), {run.controller}, seed {run.seed}")]


def plot_team_run(run, out_dir, prefix: str | None = None) -> list[Path]:
    """A decentralized run (``decentralized.simulation.TeamRun``'s fields: truth, estimates (T+1, N, 4),
    uav_positions, dt): the truth with each UAV's own estimate and path, and each UAV's position error
    against time (NaN where a UAV was down). The PNG paths."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    prefix = prefix or f"{run.controller}_seed{run.seed}_team"
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(run.truth[:, 0], run.truth[:, 1], "k-", lw=1.5, label="target (truth)")
    n = run.estimates.shape[1]
    for i in range(n):
        line, = ax.plot(run.uav_positions[:, i, 0], run.uav_positions[:, i, 1], lw=1.0, label=f"UAV {i + 1}")
        ax.plot(run.estimates[:, i, 0], run.estimates[:, i, 1], "--", lw=0.8, color=line.get_color(),
                label=f"UAV {i + 1}'s estimate")
        ax.plot(*run.uav_positions[0, i], "o", ms=4, color=line.get_color())
    ax.plot(0.0, 0.0, "b^", ms=9, label="illuminator")
    _map_axes(ax, f"decentralized {run.controller}, seed {run.seed}, {run.truth.shape[0] - 1} steps", 7)
    trajectory = _save(fig, out_dir / f"{prefix}_trajectory.png")
    fig, ax = plt.subplots(figsize=(8, 4))
    t = np.arange(run.truth.shape[0]) * run.dt
    d = run.truth[:, None, :2] - run.estimates[..., :2]
    for i in range(n):
        ax.semilogy(t, np.maximum(np.hypot(d[:, i, 0], d[:, i, 1]), 1e-3), lw=1.0, label=f"UAV {i + 1}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(f"each UAV's estimation error, decentralized {run.controller}, seed {run.seed}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return [trajectory, _save(fig, out_dir / f"{prefix}_error.png")]
