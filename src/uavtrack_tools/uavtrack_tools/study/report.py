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
from uavtrack_core.scenario import scenario_from_parameters

from . import store
from .errors import StudyError
from .figures import gospa_figure, nees_figure, rmse_figure
from .statistics import axis_rows, nees_bounds, paired
from .summary import SUMMARY_FILE

REPORT_FILE = "report.md"
FIGURES_DIR = "figures"
AXIS_FIGURES = ("rmse_mean", "pcrlb_mean", "rmse_over_pcrlb", "nees_mean", "diverged_fraction")
MULTI_AXIS_FIGURES = ("gospa_mean", "ospa_mean", "gospa_over_known_association", "targets_tracked_fraction",
                      "false_tracks", "track_swaps")
MULTI_HEADER = ["GOSPA mean (m)", "OSPA mean (m)", "GOSPA / known association", "worst target tracked",
                "false tracks per run", "swaps per run"]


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
    if scenario_from_parameters(point["scenario"]).multi_target:
        return _many_targets_section(directory, spec, point)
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
    return lines + _paired_lines(controllers, per_seed, "RMSE")


def _paired_lines(controllers: list, per_seed: dict, figure: str) -> list:
    """The paired comparisons of every two controllers on the same seeds, by the per-seed ``figure``."""
    rows = []
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            p = paired(per_seed[a], per_seed[b])
            if p is not None:
                low, high = p["ratio_mean_ci95"]
                rows.append([f"{a} / {b}", p["seeds"], p["ratio_mean"], f"[{_num(low)}, {_num(high)}]",
                             p["ratio_median"], p["win_fraction"]])
    if not rows:
        return []
    return [f"Paired on the same seeds (per-seed {figure} ratio; win: the first controller's {figure} is lower):",
            "", *_table(["pair", "seeds", "ratio mean", "mean's bootstrap 95% CI", "ratio median", "first wins on"],
                        rows), ""]


def _many_targets_section(directory: Path, spec: dict, point: dict) -> list:
    """A point with many targets: GOSPA against time, and the paired comparisons by per-seed GOSPA."""
    index, controllers = point["index"], spec["controllers"]
    table = store.read_results(directory, index, columns=["controller", "seed", "gospa_mean", "gospa"])
    names = table.column("controller").to_pylist()
    curves, per_seed = {}, {}
    for controller in controllers:
        rows = table.filter([n == controller for n in names])
        curves[controller] = store.curves(rows, "gospa")
        per_seed[controller] = dict(zip(rows.column("seed").to_pylist(), rows.column("gospa_mean").to_pylist()))
    title = _point_title(point["values"])
    png = gospa_figure(curves, float(point["scenario"]["dt"]), title, directory / FIGURES_DIR / f"gospa-p{index:04d}.png")
    return [f"### Point {index}: {title}", "", f"![GOSPA against time, point {index}]({FIGURES_DIR}/{png.name})", "",
            *_paired_lines(controllers, per_seed, "GOSPA")]





def _explained(single: list, many: list, seeds: int, low: float, high: float) -> str:
    """What the report's figures are, for the kinds of cell it has."""
    text = ""
    if single:
        text += (f" RMSE: per step over the seeds, averaged over steps 1..T; PCRLB likewise from each seed's bound; "
                 f"NEES: a consistent filter's mean over {seeds} seeds lies in [{low:.2f}, {high:.2f}] at a step "
                 f"with probability 0.95 (mean 4).")
    if many:
        text += (" GOSPA and OSPA: over the confirmed tracks' positions, per step, averaged over steps 1..T and the "
                 "seeds; against the bank of EKFs told the true association (docs/many_targets.md).")
    return text


def write_report(directory) -> Path:
    """Write ``DIR/report.md`` and ``DIR/figures/*.png``; the report's path. ``StudyError`` if DIR is not a
    finished study."""
    directory = Path(directory)
    spec, summary = _load(directory)
    grid, controllers = spec["grid"], spec["controllers"]
    cells = summary["cells"]
    seeds = summary["seeds"]
    single = [c for c in cells if "gospa_mean" not in c]
    many = [c for c in cells if "gospa_mean" in c]
    low, high = nees_bounds(seeds)
    lines = ["# Study report", "",
             f"Scenario: `{spec['scenario'] or 'the built-in paper scenario'}`; controllers: "
             f"{', '.join(controllers)}; {seeds} seeds x {spec['steps']} steps per cell; "
             f"{summary['points']} grid point(s)" + (": " + "; ".join(f"`{k}` in {v}" for k, v in grid.items())
                                                     if grid else "") + ".", "",
             f"Flown in {_num(summary['wall_s'])} s wall ({_num(summary['controller_steps_per_s'])} controller-steps/s, "
             f"{_num(summary['cpu_s'])} CPU s in {summary['tasks']} tasks)." + _explained(single, many, seeds, low, high),
             "", "## Cells", ""]
    if single:
        lines += _table([*grid, "controller", "seeds", "RMSE mean (m)", "PCRLB mean (m)", "RMSE / PCRLB", "NEES mean",
                         "diverged", "last-100 RMSE (m)"],
                        [[*(c["params"][k] for k in grid), c["controller"], c["seeds"], c["rmse_mean"], c["pcrlb_mean"],
                          c["rmse_over_pcrlb"], c["nees_mean"], c["diverged_fraction"], c["final100_rmse"]]
                         for c in single]) + [""]
    if many:
        lines += ["Cells with many targets (GOSPA and OSPA over the confirmed tracks, time-averaged; the worst "
                  "target's tracked fraction over the seeds):", ""]
        lines += _table([*grid, "controller", "seeds", *MULTI_HEADER],
                        [[*(c["params"][k] for k in grid), c["controller"], c["seeds"],
                          *(c[f] for f in MULTI_AXIS_FIGURES)] for c in many]) + [""]
    for key in grid:
        lines += [f"## By `{key}`", "", f"Each figure averaged over the cells at that value of `{key}`.", ""]
        if single:
            lines += _table([key, "controller", "cells", "RMSE mean (m)", "PCRLB mean (m)", "RMSE / PCRLB",
                             "NEES mean", "diverged"],
                            [[value, controller, n, *(means[f] for f in AXIS_FIGURES)]
                             for value, controller, n, means in axis_rows(single, key, controllers, AXIS_FIGURES)
                             if n]) + [""]
        if many:
            lines += _table([key, "controller", "cells", *MULTI_HEADER],
                            [[value, controller, n, *(means[f] for f in MULTI_AXIS_FIGURES)]
                             for value, controller, n, means in axis_rows(many, key, controllers,
                                                                          MULTI_AXIS_FIGURES) if n]) + [""]
    lines += ["## Per grid point", ""]
    for point in spec["points"]:
        lines += _point_section(directory, spec, point)
    text = "\n".join(lines).rstrip() + "\n"
    return write_atomic(directory / REPORT_FILE, lambda stream: stream.write(text))
