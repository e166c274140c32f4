"""Headless plots are written atomically; the benchmark script writes its JSON contract."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from uavtrack_core import metrics, plots
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import simulate

ROOT = Path(__file__).resolve().parents[3]
PNG = b"\x89PNG\r\n\x1a\n"


def test_plot_run_and_monte_carlo(tmp_path):
    scenario = load_scenario()
    runs = [simulate(scenario, "osa", seed=s, steps=40) for s in range(2)]
    paths = plots.plot_run(runs[0], tmp_path / "run")
    assert [p.name for p in paths] == ["osa_seed0_trajectory.png", "osa_seed0_error.png"]
    summaries = {"osa": metrics.summarize_runs(runs, scenario),
                 "none": metrics.summarize_runs([simulate(scenario, "none", seed=0, steps=40)], scenario)}
    paths += plots.plot_monte_carlo(summaries, tmp_path / "mc", dt=scenario.dt)
    for path in paths:
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5000
    leftovers = [p for p in tmp_path.rglob("*") if p.is_file() and p not in paths]
    assert leftovers == []


def test_benchmark_json_contract(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "benchmark_tracking.py"), "--seeds", "2",
                           "--steps", "30", "--workers", "1", "--shadow-seeds", "1", "--json", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    doc = json.loads(out.read_text())
    assert doc["seeds"] == 2 and doc["steps"] == 30 and doc["wall_s"] > 0
    assert set(doc["controllers"]) == {"none", "osa", "mem", "osa-global", "mem-global"}
    required = {"rmse_mean", "nees_mean", "pcrlb_mean", "diverged_fraction", "final100_rmse",
                "step_ms_median", "step_ms_p99"}
    for figures in doc["controllers"].values():
        assert required <= set(figures)
        assert all(np.isfinite(figures[k]) for k in required)
    cost = doc["gradient_vs_global"]["cost"]
    assert cost["osa_relative_excess"]["seeds"] == 1 and cost["osa_relative_excess"]["steps_compared"] == 30
    assert cost["mem_neglogdet_excess_nats"]["steps_compared"] == 30
    assert not list(tmp_path.glob("*.tmp"))
