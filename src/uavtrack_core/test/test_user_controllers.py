"""Controllers from outside the project: loaded by module:Class and by entry point, flown offline; faults are held."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from uavtrack_core.controller_registry import ControllerNameError, resolve_controller
from uavtrack_core.scenario import ScenarioError, load_scenario
from uavtrack_core.simulation import simulate
from uavtrack_core.uav import limit_heading

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE_DIR = ROOT / "docs" / "examples" / "standoff_controller"


def install_entry_point(where: Path, name: str = "standoff", value: str = "uavtrack_standoff:StandoffController"):
    """What ``pip install`` leaves for importlib.metadata: a dist-info with entry_points.txt."""
    info = where / "uavtrack_standoff-0.1.0.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: uavtrack-standoff\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(f"[uavtrack.controllers]\n{name} = {value}\n")


FAULTY = textwrap.dedent('''
    import numpy as np

    class Raising:
        def __init__(self, model):
            self.model = model
        def plan(self, step):
            if step.index % 2 == 0:
                raise RuntimeError("boom")
            return step.headings + 0.1

    class NotANumber:
        def __init__(self, model):
            self.model = model
        def plan(self, step):
            return np.full(self.model.n_uavs, np.nan)

    class WrongShape:
        def __init__(self, model):
            self.model = model
        def plan(self, step):
            return np.zeros(self.model.n_uavs + 1)

    class Sharp:
        """Asks for 2 rad turns: the project clamps them to the turn limit."""
        def __init__(self, model):
            self.model = model
        def plan(self, step):
            return step.headings + 2.0
''')


@pytest.fixture
def on_path(tmp_path, monkeypatch):
    (tmp_path / "faulty_controllers.py").write_text(FAULTY)
    monkeypatch.syspath_prepend(str(EXAMPLE_DIR))
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


@pytest.mark.parametrize("how", ["module", "entry point"])
def test_example_controller_loads_both_ways_and_flies_offline(on_path, how):
    if how == "entry point":
        install_entry_point(on_path)
        name = "standoff"
    else:
        name = "uavtrack_standoff:StandoffController"
    from uavtrack_standoff import StandoffController

    assert resolve_controller(name) is StandoffController
    scenario = load_scenario(controller=name)
    run = simulate(scenario, steps=200, seed=2)
    assert run.controller_faults == 0
    turns = np.abs(np.angle(np.exp(1j * np.diff(run.uav_headings, axis=0))))
    assert np.all(turns <= scenario.turn_limit + 1e-9)
    # it tracks (the standoff circle is a sensible geometry), far better than not steering
    none = simulate(scenario, "none", steps=200, seed=2)
    assert np.sqrt(np.mean(run.position_errors()[1:] ** 2)) < 0.5 * np.sqrt(np.mean(none.position_errors()[1:] ** 2))


@pytest.mark.parametrize("name, message", [
    ("nosuchname", "unknown controller 'nosuchname'"),
    ("no_such_module_xyz:Cls", "cannot import module 'no_such_module_xyz'"),
    ("faulty_controllers:Missing", "has no attribute 'Missing'"),
    ("faulty_controllers:", "expected 'package.module:Class'"),
])
def test_a_bad_name_is_refused_before_anything_runs(on_path, name, message):
    with pytest.raises(ControllerNameError, match=message):
        resolve_controller(name)
    with pytest.raises(ScenarioError, match="parameter 'controller'"):
        load_scenario(controller=name)


def test_a_broken_entry_point_names_it(on_path):
    install_entry_point(on_path, "broken", "no_such_module_xyz:Cls")
    with pytest.raises(ControllerNameError, match="'broken' \\(entry point 'no_such_module_xyz:Cls'\\)"):
        resolve_controller("broken")


@pytest.mark.parametrize("cls, every_step, text", [
    ("Raising", False, "plan raised RuntimeError: boom"),
    ("NotANumber", True, "non-finite headings"),
    ("WrongShape", True, "shape (3,), expected (2,)"),
])
def test_a_faulty_controller_is_a_recorded_fault_and_held_heading(on_path, cls, every_step, text):
    scenario = load_scenario(controller=f"faulty_controllers:{cls}")
    run = simulate(scenario, steps=30, seed=0)
    assert run.controller_faults == (30 if every_step else 15)
    assert text in run.controller_last_fault and cls in run.controller_last_fault
    assert np.all(np.isfinite(run.estimate))
    held = [k for k in range(1, 31) if (every_step or k % 2 == 0)]
    for k in held:   # held, up to the ulp of the heading's quaternion round trip
        np.testing.assert_allclose(run.uav_headings[k], run.uav_headings[k - 1], rtol=0, atol=1e-15)


def test_headings_beyond_the_turn_limit_are_clamped_and_counted(on_path):
    scenario = load_scenario(controller="faulty_controllers:Sharp")
    run = simulate(scenario, steps=20, seed=0)
    assert run.controller_faults == 0 and run.controller_clamped == 20 * scenario.n_uavs
    for k in range(1, 21):
        for prev, new in zip(run.uav_headings[k - 1], run.uav_headings[k]):
            assert limit_heading(prev, prev + 2.0, scenario.turn_limit)[0] == pytest.approx(new, abs=1e-12)
