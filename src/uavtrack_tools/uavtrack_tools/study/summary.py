"""``summary.json``: per cell (point, controller) the Monte-Carlo figures of ``metrics.summarize_runs``, and the
study's wall time and throughput.

Per cell: ``point``, ``params`` (the grid's values), ``controller``, ``seeds``, ``rmse_mean`` (mean over k = 1..T
of ``RMSE_k``, the RMSE over the cell's seeds), ``nees_mean``, ``pcrlb_mean``, ``rmse_over_pcrlb``,
``diverged_fraction``, ``final100_rmse``, ``final_error_median`` and the base's compute per step
(``step_ms_median``, ``step_ms_p99``). A cell with many targets has, instead of the single target's figures (None),
the means over its seeds of ``gospa_mean``, ``ospa_mean``, ``false_tracks`` and ``track_swaps``,
``gospa_over_known_association`` (the ratio of the means), ``targets_tracked_fraction`` (the worst seed's worst
target) and ``runs_with_lost_target`` (seeds whose worst target was tracked on less than 0.99 of its steps). Study: ``wall_s`` (every session's, added), ``controller_steps``
(rows x steps), ``controller_steps_per_s`` and ``cpu_s`` (the tasks' CPU time).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavtrack_core import metrics
from uavtrack_core.files import write_json_atomic

from . import store

SUMMARY_FILE = "summary.json"
CELL_KEYS = ("rmse_mean", "nees_mean", "pcrlb_mean", "rmse_over_pcrlb", "diverged_fraction", "final100_rmse",
             "final_error_median", "step_ms_median", "step_ms_p99")
_COLUMNS = ["controller", "seed", "squared_error", "nees", "pcrlb", "step_ms", "final_error", "diverged"]


def cell_runs(table, controller: str) -> list:
    """The ``metrics.RunMetrics`` of one controller's rows of a point's table, in seed order."""
    mask = np.asarray(table.column("controller").to_pylist()) == controller
    rows = table.filter(mask)
    sq, nees, bound = (store.curves(rows, name) for name in store.CURVES)
    step_s = store.curves(rows, "step_ms").astype(float) / 1e3
    seeds = rows.column("seed").to_pylist()
    final, diverged = rows.column("final_error").to_pylist(), rows.column("diverged").to_pylist()
    return [metrics.RunMetrics(controller, seeds[i], sq[i], nees[i], bound[i], step_s[i], final[i], diverged[i])
            for i in range(len(seeds))]


def cell_figures(runs: list, scenario) -> dict:
    """``summarize_runs`` of a cell, the keys of ``CELL_KEYS``."""
    figures = metrics.summarize_runs(runs, scenario)
    return {k: figures[k] for k in CELL_KEYS}


MULTI_CELL_KEYS = ("gospa_mean", "ospa_mean", "gospa_over_known_association", "targets_tracked_fraction",
                   "runs_with_lost_target", "false_tracks", "track_swaps")


def many_target_figures(table, controller: str) -> dict:
    """A many-targets cell's figures (``MULTI_CELL_KEYS``, the single target's None) from its rows."""
    rows = table.filter(np.asarray(table.column("controller").to_pylist()) == controller)
    value = {name: np.asarray(rows.column(name).to_pylist(), dtype=float) for name in store.MULTI_FIGURES}
    step_ms = store.curves(rows, "step_ms").astype(float)[:, 1:]
    bank = float(np.mean(value["gospa_known_association_mean"]))
    return {**{k: None for k in CELL_KEYS},
            "gospa_mean": float(np.mean(value["gospa_mean"])), "ospa_mean": float(np.mean(value["ospa_mean"])),
            "gospa_over_known_association": float(np.mean(value["gospa_mean"])) / bank if bank > 0 else None,
            "targets_tracked_fraction": float(np.min(value["targets_tracked_fraction"])),
            "runs_with_lost_target": int(np.sum(value["targets_tracked_fraction"] < 0.99)),
            "false_tracks": float(np.mean(value["false_tracks"])), "track_swaps": float(np.mean(value["track_swaps"])),
            "step_ms_median": float(np.median(step_ms)), "step_ms_p99": float(np.percentile(step_ms, 99)),
            "seeds": rows.num_rows}


def summarize(directory: Path, spec, wall_s: float) -> dict:
    """Every cell's figures from the results, and the study's totals; written to ``DIR/summary.json``."""
    cells, rows = [], 0
    for point in spec.points:
        if point.scenario.multi_target:
            table = store.read_results(directory, point.index, columns=["controller", "step_ms", *store.MULTI_FIGURES])
            for controller in spec.controllers:
                figures = many_target_figures(table, controller)
                rows += figures["seeds"]
                cells.append({"point": point.index, "params": point.values, "controller": controller, **figures})
            continue
        table = store.read_results(directory, point.index, columns=_COLUMNS)
        for controller in spec.controllers:
            runs = cell_runs(table, controller)
            rows += len(runs)
            cells.append({"point": point.index, "params": point.values, "controller": controller,
                          "seeds": len(runs), **cell_figures(runs, point.scenario)})
    steps = rows * spec.steps
    tasks = store.task_metadata(directory)
    document = {
        "points": len(spec.points), "controllers": list(spec.controllers), "seeds": len(spec.seeds),
        "steps": spec.steps, "grid": {k: list(v) for k, v in spec.grid.items()}, "cells": cells,
        "tasks": len(tasks), "wall_s": round(wall_s, 3), "controller_steps": steps,
        "controller_steps_per_s": steps / wall_s if wall_s > 0 else None,
        "cpu_s": round(sum(t["cpu_s"] for t in tasks), 3),
    }
    write_json_atomic(Path(directory) / SUMMARY_FILE, document)
    return document
