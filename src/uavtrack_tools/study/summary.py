"""``summary.json``: per cell (point, controller) the Monte-Carlo figures of ``metrics.summarize_runs``, and the
study's wall time and throughput.

Per cell: ``point``, ``params`` (the grid's values), ``controller``, ``seeds``, ``rmse_mean`` (mean over k = 1..T
of ``RMSE_k``, the RMSE over the cell's seeds), ``nees_mean``, ``pcrlb_mean``, ``rmse_over_pcrlb``,
``diverged_fraction``, ``final100_rmse``, ``final_error_median`` and the base's compute per step
(``step_ms_median``, ``step_ms_p99``). Study: ``wall_s`` (every session's, added), ``controller_steps``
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


def summarize(directory: Path, spec, wall_s: float) -> dict:
    """Every cell's figures from the results, and the study's totals; written to ``DIR/summary.json``."""
    cells, rows = [], 0
    for point in spec.points:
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
