"""The benchmark's yardstick (``scripts/bare_loop.py``) runs to its end in both layouts: it reuses the
fleet's shared truth (``uavtrack_uav.fleet.share_truth``), so a change there must keep it working."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "benchmark_system.py"


def load_benchmark():
    spec = importlib.util.spec_from_file_location("benchmark_system", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("processes", [3, 1], ids=["a process per UAV", "one fleet"])
def test_the_bare_loop_completes_its_steps(processes):
    """Each run claims its own ROS_DOMAIN_ID with localhost discovery (``bare_run``) and stops its
    processes whatever happens."""
    benchmark = load_benchmark()
    benchmark.BARE_LOOP_TIMEOUT_S = 120.0       # 20 steps; the benchmark's 300 s is for 64 UAVs
    figures = benchmark.bare_run(3, processes, 20)
    assert figures["loop_steps_per_s"] > 0
    assert set(figures["cpu_s_per_step"]) >= {"sim", "uav", "base"}
