"""``write_report(DIR)``: a finished study's Markdown report (``DIR/report.md``) and its PNGs (``DIR/figures/``).

Sections: the study (scenario, controllers, seeds, steps, grid; wall time and throughput), every cell's
figures (``summary.json``), one table per grid axis (each figure averaged over the cells at that value),
and per grid point the RMSE and NEES figures (``figures``) and the paired comparisons of the controllers
on the same seeds (``statistics.paired``: per-seed RMSE ratio mean and median, win fraction, bootstrap
95% interval of the mean ratio). Written from the results only: running it twice gives the same report.
"""

from __future__ import annotations

import json
from pathlib import Path

from uavtrack_core.files import write_atomic

from . import store
from .errors import StudyError
from .figures import nees_figure, rmse_figure
from .statistics import axis_rows, nees_bounds, paired
from .summary import SUMMARY_FILE

REPORT_FILE = "report.md"
FIGURES_DIR = "figures"
AXIS_FIGURES = ("rmse_mean", "pcrlb_mean", "rmse_over_pcrlb", "nees_mean", "diverged_fraction")


def _num(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.0f}" if abs(value) >= 1e4 else f"{value:.4g}"
    return str(value)


def _table(header: list, rows: list) -> list:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return lines + ["| " + " | ".join(_num(v).replace("|", "\\|") for v in row) + " |" for row in rows]


def _load(directory: Path) -> tuple:
    stored = store.read_study(directory)
    if stored is None:
        raise StudyError(f"{directory} is not a study directory (no {store.STUDY_FILE})", str(directory))
    path = directory / SUMMARY_FILE
    if not path.is_file():
        raise StudyError(f"{directory}: the study is not finished (no {SUMMARY_FILE}): run it again with --resume",
                         str(directory))
    return stored["spec"], json.loads(path.read_text())


def _point_title(values: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in values.items()) or "the scenario as given"


def _point_section(directory: Path, spec: dict, point: dict) -> list:
    """A point's figures and paired comparisons."""
    index, controllers = point["index"], spec["controllers"]
    table = store.read_results(directory, index, columns=["controller", "seed", "rmse", *store.CURVES])
    names = table.column("controller").to_pylist()
    curves, per_seed = {}, {}
    for controller in controllers:
        rows = table.filter([n == controller for n in names])
        curves[controller] = {name: store.curves(rows, name) for name in store.CURVES}
        per_seed[controller] = dict(zip(rows.column("seed").to_pylist(), rows.column("rmse").to_pylist()))
    title = _point_title(point["values"])
    dt = float(point["scenario"]["dt"])
    folder = directory / FIGURES_DIR
    rmse_png = rmse_figure(curves, dt, title, folder / f"rmse-p{index:04d}.png")
    nees_png = nees_figure(curves, dt, title, folder / f"nees-p{index:04d}.png")
    lines = [f"### Point {index}: {title}", "",
             f"![RMSE against time, point {index}]({FIGURES_DIR}/{rmse_png.name})", "",
             f"![NEES against time, point {index}]({FIGURES_DIR}/{nees_png.name})", ""]
    rows = []
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            p = paired(per_seed[a], per_seed[b])
            if p is not None:
                low, high = p["ratio_mean_ci95"]
                rows.append([f"{a} / {b}", p["seeds"], p["ratio_mean"], f"[{_num(low)}, {_num(high)}]",
                             p["ratio_median"], p["win_fraction"]])
    if rows:
        lines += ["Paired on the same seeds (per-seed RMSE ratio; win: the first controller's RMSE is lower):", "",
                  *_table(["pair", "seeds", "ratio mean", "mean's bootstrap 95% CI", "ratio median",
                           "first wins on"], rows), ""]
    return lines


def write_report(directory) -> Path:
    """Write ``DIR/report.md`` and ``DIR/figures/*.png``; the report's path. ``StudyError`` if DIR is not a
    finished study."""
    directory = Path(directory)
    spec, summary = _load(directory)
    grid, controllers = spec["grid"], spec["controllers"]
    cells = summary["cells"]
    seeds = summary["seeds"]
    low, high = nees_bounds(seeds)
    lines = ["# Study report", "",
             f"Scenario: `{spec['scenario'] or 'the built-in paper scenario'}`; controllers: "
             f"{', '.join(controllers)}; {seeds} seeds x {spec['steps']} steps per cell; "
             f"{summary['points']} grid point(s)" + (": " + "; ".join(f"`{k}` in {v}" for k, v in grid.items())
                                                     if grid else "") + ".", "",
             f"Flown in {_num(summary['wall_s'])} s wall ({_num(summary['controller_steps_per_s'])} controller-steps/s, "
             f"{_num(summary['cpu_s'])} CPU s in {summary['tasks']} tasks). RMSE: per step over the seeds, averaged "
             f"over steps 1..T; PCRLB likewise from each seed's bound; NEES: a consistent filter's mean over "
             f"{seeds} seeds lies in [{low:.2f}, {high:.2f}] at a step with probability 0.95 (mean 4).", "",
             "## Cells", ""]
    lines += _table([*grid, "controller", "seeds", "RMSE mean (m)", "PCRLB mean (m)", "RMSE / PCRLB", "NEES mean",
                     "diverged", "last-100 RMSE (m)"],
                    [[*(c["params"][k] for k in grid), c["controller"], c["seeds"], c["rmse_mean"], c["pcrlb_mean"],
                      c["rmse_over_pcrlb"], c["nees_mean"], c["diverged_fraction"], c["final100_rmse"]]
                     for c in cells]) + [""]
    for key in grid:
        lines += [f"## By `{key}`", "", f"Each figure averaged over the cells at that value of `{key}`.", ""]
        lines += _table([key, "controller", "cells", "RMSE mean (m)", "PCRLB mean (m)", "RMSE / PCRLB", "NEES mean",
                         "diverged"], [[value, controller, n, *(means[f] for f in AXIS_FIGURES)]
                                       for value, controller, n, means in axis_rows(cells, key, controllers,
                                                                                    AXIS_FIGURES)]) + [""]
    lines += ["## Per grid point", ""]
    for point in spec["points"]:
        lines += _point_section(directory, spec, point)
    text = "\n".join(lines).rstrip() + "\n"
    return write_atomic(directory / REPORT_FILE, lambda stream: stream.write(text))
