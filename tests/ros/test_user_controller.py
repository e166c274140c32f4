"""A controller from outside the project flies the ROS graph (lockstep equals offline); a faulty one never stops the base."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from uavtrack_msgs_py import diagnostics, topics
from uavtrack_tools.bag import read_bag

from .helpers import ROOT, bag_estimates, run_system, summary

sys.path.insert(0, str(ROOT / "src" / "uavtrack_core" / "test"))
from test_user_controllers import EXAMPLE_DIR, FAULTY, install_entry_point  # noqa: E402


def _with_path(env: dict, monkeypatch, *folders) -> dict:
    """The run's children and this test process both find the controller's module (and entry point)."""
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, folders), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    for folder in folders:
        monkeypatch.syspath_prepend(str(folder))
    return env


@pytest.mark.parametrize("how", ["module", "entry point"])
def test_example_controller_in_the_ros_graph_equals_offline(ros_env, tmp_path, monkeypatch, how):
    where = tmp_path / "site"
    where.mkdir()
    if how == "entry point":
        install_entry_point(where)
    name = "standoff" if how == "entry point" else "uavtrack_standoff:StandoffController"
    env = _with_path(ros_env, monkeypatch, EXAMPLE_DIR, where)
    out = tmp_path / "run"
    result = run_system(env, out, "--controller", name, "--steps", "60", "--seed", "4")
    assert result.returncode == 0, result.stdout + result.stderr
    assert summary(out)["controller"] == name and summary(out)["complete"]
    from uavtrack_core.scenario import load_scenario
    from uavtrack_core.simulation import simulate

    est = bag_estimates(out)
    ros = np.array([est[k] for k in range(61)])
    offline = simulate(load_scenario(out / "params.yaml"))
    assert offline.controller_faults == 0
    np.testing.assert_array_equal(ros, offline.estimate)


def test_a_raising_controller_is_a_fault_and_the_base_goes_on(ros_env, tmp_path, monkeypatch):
    (tmp_path / "faulty_controllers.py").write_text(FAULTY)
    env = _with_path(ros_env, monkeypatch, tmp_path)
    out = tmp_path / "run"
    result = run_system(env, out, "--controller", "faulty_controllers:Raising", "--steps", "30")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 30
    last = None
    for m in read_bag(out / "bag", topics=[topics.DIAGNOSTICS]):
        values = diagnostics.status_values(m.message, diagnostics.FILTER_STATUS)
        if values is not None:
            last = values
    assert last is not None and int(last["controller_faults_total"]) == 15   # every even step of 1..30
    assert "plan raised RuntimeError: boom" in last["controller_last_fault"]
    log = (out / "logs" / "base_station.log").read_text()
    assert "controller faults so far" in log and "finished" in log


def test_a_bad_controller_name_is_exit_2_and_starts_nothing(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--controller", "no_such_module_xyz:Cls", "--steps", "5")
    assert result.returncode == 2
    assert "cannot import module 'no_such_module_xyz'" in result.stdout + result.stderr
    assert not (out / "logs").exists()


def test_receding_horizon_in_the_ros_graph_equals_offline(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_system(ros_env, out, "--controller", "osa-rh", "--steps", "40", "--seed", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    assert summary(out)["controller"] == "osa-rh"
    from uavtrack_core.scenario import load_scenario
    from uavtrack_core.simulation import simulate

    est = bag_estimates(out)
    np.testing.assert_array_equal(np.array([est[k] for k in range(41)]),
                                  simulate(load_scenario(out / "params.yaml")).estimate)
