"""Running the orchestrator and reading its run directory in tests."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
RUN_SYSTEM = ROOT / "scripts" / "run_system.py"


def run_system(env: dict, out: Path, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """run_system.py on the test's own domain id; raises on a hang (timeout)."""
    return subprocess.run([sys.executable, str(RUN_SYSTEM), "--domain-id", env["ROS_DOMAIN_ID"],
                           "--out", str(out), "--quiet", "--no-plots", *args],
                          env=env, capture_output=True, text=True, timeout=timeout)


def start_run_system(env: dict, out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(RUN_SYSTEM), "--domain-id", env["ROS_DOMAIN_ID"],
                             "--out", str(out), "--quiet", "--no-plots", *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def bag_estimates(out: Path) -> dict[int, np.ndarray]:
    """step -> estimated state, from the run's bag."""
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    estimates = {}
    for m in read_bag(out / "bag", topics=["/target/estimate"]):
        state, _cov, k = conversions.estimate_from_message(m.message, 1.0)
        estimates[k] = state
    return estimates


def offline_estimates(out: Path) -> np.ndarray:
    """The offline simulation of the run's own params file."""
    from uavtrack_core.scenario import load_scenario
    from uavtrack_core.simulation import simulate

    return simulate(load_scenario(out / "params.yaml")).estimate


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purpose
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
