"""The launch files' graph (``launch_graph``): the processes and params file run_system would use for the
same options, the arguments validated as run_system validates its options, nothing written on a bad one."""

from __future__ import annotations

import pytest
import yaml

from uavtrack_bringup.launch_graph import ARGUMENTS, launch_graph
from uavtrack_core.scenario import ScenarioError, load_scenario, params_document
from uavtrack_tools.run.layout import graph_processes
from uavtrack_tools.run.options import run_scenario

DEFAULTS = {name: default for name, default, _text in ARGUMENTS}


def test_the_defaults_are_the_paper_scenario_and_run_systems_processes(tmp_path):
    graph = launch_graph(DEFAULTS, tmp_path)
    assert graph.processes == graph_processes(2, 1)
    assert graph.managed_nodes == ["/sim", "/uav1/uav", "/uav2/uav", "/base_station"]
    assert graph.autostart and graph.startup_timeout == 60.0
    assert yaml.safe_load(graph.params_file.read_text()) == params_document(run_scenario())


def test_arguments_override_the_params_file_as_run_systems_options_do(tmp_path):
    values = dict(DEFAULTS, uavs="4", controller="mem", seed="3", steps="40", mode="realtime", rate="5",
                  uav_processes="2", use_sim_time="false", autostart="false")
    graph = launch_graph(values, tmp_path)
    assert [p.name for p in graph.processes] == ["sim", "fleet1", "fleet2", "base_station"]
    assert all(("use_sim_time", "false") in p.parameters for p in graph.processes if p.name != "sim")
    assert graph.managed_nodes == ["/sim", "/uav1/uav", "/uav2/uav", "/uav3/uav", "/uav4/uav", "/base_station"]
    assert not graph.autostart
    written = load_scenario(graph.params_file)
    expected = run_scenario(None, seed=3, steps=40, mode="realtime", rate=5.0, uavs=4, controller="mem")
    assert params_document(written) == params_document(expected)


def test_a_params_file_of_ones_own_is_the_base_of_the_overrides(tmp_path):
    own = tmp_path / "mine.yaml"
    document = params_document(run_scenario(None, seed=11, steps=70))
    own.write_text(yaml.safe_dump(document))
    graph = launch_graph(dict(DEFAULTS, params_file=str(own), steps="30"), tmp_path / "out")
    written = load_scenario(graph.params_file)
    assert (written.seed, written.steps) == (11, 30)


@pytest.mark.parametrize(("name", "value", "message"), [
    ("seed", "x", "launch argument 'seed' must be an integer, got 'x'"),
    ("rate", "fast", "launch argument 'rate' must be a number, got 'fast'"),
    ("uavs", "0", "uavs"),
    ("controller", "nope", "nope"),
    ("mode", "sometimes", "sometimes"),
    ("uav_processes", "3", "launch argument 'uav_processes' must be in [1, N = 2], got 3"),
    ("use_sim_time", "yes", "launch argument 'use_sim_time' must be true or false, got 'yes'"),
    ("startup_timeout", "0", "launch argument 'startup_timeout' must be positive"),
    ("params_file", "/nonexistent/params.yaml", "launch argument 'params_file': no such file"),
])
def test_a_bad_argument_is_named_and_nothing_is_written(tmp_path, name, value, message):
    with pytest.raises(ScenarioError) as raised:
        launch_graph(dict(DEFAULTS, **{name: value}), tmp_path / "out")
    assert message in str(raised.value)
    assert not (tmp_path / "out").exists()
