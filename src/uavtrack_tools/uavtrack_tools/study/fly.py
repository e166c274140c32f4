"""The pure per-task function a worker runs: ``fly_task(task)`` flies a chunk of seeds of a group of cells.

ROS-free and file-free (the task carries its scenario's parameters; the result travels back to the client,
which writes it), so any worker process of the project's environment can import and run it. Per row
(controller, seed), from ``SeedRuns.run_metrics`` (steps 0..T, step 0 the initial estimate):

* ``rmse = sqrt(mean_{k=1..T} ||e_k[:2]||^2)``, ``final_error = ||e_T[:2]||``, ``nees_mean = mean_{k=1..T} NEES_k``,
  ``pcrlb_mean = mean_{k=1..T} sqrt(tr([J_k^-1]_pos))``, ``diverged`` (final error above the threshold);
* the per-step arrays ``squared_error`` (``||e_k[:2]||^2``), ``nees``, ``pcrlb`` (``tr([J_k^-1]_pos)``), each
  (T+1,), exactly as ``metrics.run_metrics`` of ``simulate`` of that seed, and ``step_ms`` (the base's compute
  per step, a measurement: float32);
* with shadows: ``cost`` and ``shadow_cost`` (T,) of the shadowed rows (None elsewhere).

A point with many targets flies ``multitarget.simulation.simulate_multi`` per (controller, seed) instead; its
rows carry ``multitarget.simulation.summary``'s figures (``MULTI_FIGURES``) and the per-step ``gospa`` (T+1,
NaN at step 0), the single-target figures NaN and their curves None. A decentralized point flies
``decentralized.simulation.simulate_team`` (``_fly_team``).
"""

from __future__ import annotations

import ctypes
import time

import numpy as np

from uavtrack_core.montecarlo import simulate_together
from uavtrack_core.multitarget import ospa
from uavtrack_core.multitarget.simulation import simulate_multi, summary
from uavtrack_core.scenario import scenario_from_parameters

#: a many-targets row's figures (``multitarget.simulation.summary``'s keys)
MULTI_FIGURES = ("gospa_mean", "ospa_mean", "gospa_known_association_mean", "targets_tracked_fraction",
                 "false_tracks", "track_swaps")

_SCENARIOS: dict = {}
_MEMORY_HELD = False


def hold_freed_memory() -> None:
    """Keep freed heap memory in the process (glibc's ``mallopt``; elsewhere nothing): by default a freed
    block above 128 KB, or a free heap top above twice that, goes back to the kernel, and the search's
    numpy temporaries of a few hundred KB then page-fault in again at every call (335 000 faults in
    300 steps of none+osa+osa-global, a third of its CPU on a VM). Dask's workers start with a low
    ``MALLOC_TRIM_THRESHOLD_``; this overrides it for the process."""
    global _MEMORY_HELD
    if _MEMORY_HELD:
        return
    _MEMORY_HELD = True
    try:
        libc = ctypes.CDLL(None)
        libc.mallopt(-1, 1 << 30)     # M_TRIM_THRESHOLD: no trimming below 1 GB of free top
        libc.mallopt(-3, 32 << 20)    # M_MMAP_THRESHOLD: heap, not mmap, up to 32 MB (glibc's maximum)
    except (OSError, AttributeError):
        pass


def _scenario(parameters: dict):
    """The scenario of a point, built once per process (the draws cache of ``montecarlo`` keys on it)."""
    key = repr(sorted(parameters.items()))
    found = _SCENARIOS.get(key)
    if found is None:
        if len(_SCENARIOS) > 64:
            _SCENARIOS.clear()
        found = _SCENARIOS[key] = scenario_from_parameters(parameters)
    return found


def fly_task(task) -> dict:
    """Fly ``task`` (a ``tasks.Task``): ``{"key", "cpu_s", "wall_s", "columns"}``, the columns one entry per
    (controller, seed) row, controller-major in the task's order."""
    hold_freed_memory()
    started, cpu = time.perf_counter(), time.process_time()
    scenario = _scenario(task.parameters)
    if scenario.multi_target or scenario.team.decentralized:
        rows = (_fly_team if scenario.team.decentralized else _fly_many_targets)(task, scenario)
        return {"key": task.key, "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - started,
                "columns": rows}
    shadowed = set(task.shadow_seeds)
    runs = simulate_together(scenario, list(task.controllers), list(task.seeds), steps=task.steps,
                             shadows=task.shadows or None, shadow_seeds=task.shadow_seeds)
    rows = {name: [] for name in ("controller", "seed", "rmse", "final_error", "nees_mean", "pcrlb_mean", "diverged",
                                  "squared_error", "nees", "pcrlb", "step_ms", "cost", "shadow_cost")}
    for name, seed_runs in zip(task.controllers, runs):
        for i, m in enumerate(seed_runs.run_metrics(scenario)):
            rows["controller"].append(name)
            rows["seed"].append(m.seed)
            rows["rmse"].append(float(np.sqrt(np.mean(m.squared_error[1:]))))
            rows["final_error"].append(m.final_error)
            rows["nees_mean"].append(float(np.nanmean(m.nees[1:])))
            rows["pcrlb_mean"].append(float(np.mean(np.sqrt(m.pcrlb[1:]))))
            rows["diverged"].append(m.diverged)
            rows["squared_error"].append(m.squared_error)
            rows["nees"].append(m.nees)
            rows["pcrlb"].append(m.pcrlb)
            rows["step_ms"].append((1e3 * m.step_seconds).astype(np.float32))
            shadow = name in task.shadows and m.seed in shadowed
            rows["cost"].append(seed_runs.cost[i, 1:].copy() if shadow else None)
            rows["shadow_cost"].append(seed_runs.shadow_cost[i, 1:].copy() if shadow else None)
    return {"key": task.key, "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - started,
            "columns": rows}


def _fly_many_targets(task, scenario) -> dict:
    """The rows of a point with many targets: ``simulate_multi`` of each (controller, seed) and its summary."""
    rows = {name: [] for name in ("controller", "seed", "rmse", "final_error", "nees_mean", "pcrlb_mean", "diverged",
                                  "squared_error", "nees", "pcrlb", "step_ms", "cost", "shadow_cost", "gospa",
                                  *MULTI_FIGURES)}
    cutoff, order = scenario.targets.ospa_cutoff, scenario.targets.ospa_order
    for name in task.controllers:
        for seed in task.seeds:
            run = simulate_multi(scenario, name, seed, task.steps)
            figures = summary(run, scenario)
            rows["controller"].append(name)
            rows["seed"].append(int(seed))
            for key in ("rmse", "final_error", "nees_mean", "pcrlb_mean"):
                rows[key].append(float("nan"))
            rows["diverged"].append(False)
            for key in ("squared_error", "nees", "pcrlb", "cost", "shadow_cost"):
                rows[key].append(None)
            rows["step_ms"].append((1e3 * np.asarray(run.step_seconds, dtype=float)).astype(np.float32))
            gospa = ospa.gospa_series([s[:, :2] for s in run.truth_states[1:]],
                                      [run.confirmed_xy(k) for k in range(1, run.steps + 1)], cutoff, order)
            rows["gospa"].append(np.concatenate([[np.nan], gospa]))
            for key in MULTI_FIGURES:
                rows[key].append(float(figures[key]))
    return rows


def _fly_team(task, scenario) -> dict:
    """The rows of a decentralized point: ``decentralized.simulation.simulate_team`` of each (controller,
    seed). ``rmse`` and ``final_error`` are the worst UAV's, ``nees_mean`` the UAVs' mean
    (``decentralized.metrics.estimate_figures``); per step, ``squared_error`` is the worst UAV's and ``nees``
    the UAVs' mean; no PCRLB (NaN, None) and no compute time per step (NaN)."""
    from uavtrack_core.decentralized.metrics import estimate_figures, nees_of
    from uavtrack_core.decentralized.simulation import simulate_team

    rows = {name: [] for name in ("controller", "seed", "rmse", "final_error", "nees_mean", "pcrlb_mean", "diverged",
                                  "squared_error", "nees", "pcrlb", "step_ms", "cost", "shadow_cost")}
    for name in task.controllers:
        flown = scenario.with_parameters(controller=name)
        for seed in task.seeds:
            run = simulate_team(flown, seed, task.steps)
            figures = estimate_figures(run.truth, run.estimates, run.covariances, scenario.divergence_threshold)
            d = run.truth[:, None, :2] - run.estimates[..., :2]
            rows["controller"].append(name)
            rows["seed"].append(int(seed))
            rows["rmse"].append(figures["position_rmse"])
            rows["final_error"].append(figures["final_position_error"])
            rows["nees_mean"].append(float(np.mean(figures["per_uav_nees_mean"])))
            rows["pcrlb_mean"].append(float("nan"))
            rows["diverged"].append(figures["diverged"])
            rows["squared_error"].append(np.max(d[..., 0] ** 2 + d[..., 1] ** 2, axis=1))
            rows["nees"].append(np.mean(nees_of(run.truth, run.estimates, run.covariances), axis=1))
            rows["pcrlb"].append(None)
            rows["step_ms"].append(np.full(task.steps + 1, np.nan, dtype=np.float32))
            rows["cost"].append(None)
            rows["shadow_cost"].append(None)
    return rows
