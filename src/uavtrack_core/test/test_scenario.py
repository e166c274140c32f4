"""The scenario params file: the paper's defaults and every validation error naming its key."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from uavtrack_core.scenario import ScenarioError, load_scenario, write_params_file


def _write(tmp_path, params: dict, name="scenario.yaml"):
    """A params file holding ``params`` (dotted keys nested) under /**: ros__parameters."""
    tree: dict = {}
    for key, value in params.items():
        node = tree
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": tree}}))
    return path


def test_defaults_are_the_paper_scenario():
    s = load_scenario()
    assert s.dt == 1.0 and s.steps == 900 and s.n_uavs == 2
    np.testing.assert_array_equal(s.target_initial_state, [1000.0, -1000.0, -15.0, 15.0])
    np.testing.assert_array_equal(s.uav_initial_positions, [[250.0, 250.0], [200.0, 200.0]])
    np.testing.assert_allclose(s.uav_initial_headings, [5 * math.pi / 18, math.pi / 6])
    np.testing.assert_array_equal(s.process_noise_diag, [10.0, 10.0, 3.0, 3.0])
    np.testing.assert_array_equal(s.measurement_variances, [80.0, 80.0, 10.0, 10.0])
    assert s.uav_speed == 10.0 and s.turn_limit == pytest.approx(math.radians(30))
    assert s.divergence_threshold == 1000.0


def test_round_trip_through_a_written_file(tmp_path):
    s = load_scenario(uav__speed=12.5)
    path = write_params_file(s, tmp_path / "out.yaml")
    again = load_scenario(path)
    assert again.uav_speed == 12.5 and again.parameters == s.parameters
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("key,value", [
    ("uav.sped", 10.0),
    ("filter.initial_covariance", [1.0, 1.0, 1.0, 1.0]),
    ("turn_limit", 0.5),
])
def test_unknown_key(tmp_path, key, value):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_write(tmp_path, {key: value}))
    assert err.value.key == key and key in str(err.value)


@pytest.mark.parametrize("key,value", [
    ("dt", "fast"),
    ("dt", True),
    ("steps", 1.5),
    ("steps", "900"),
    ("seed", [1]),
    ("controller", 3),
    ("uav.speed", [10.0]),
    ("uav.initial_x", "250"),
    ("target.initial_state", [1000.0, "x", 0.0, 0.0]),
    ("measurement.delay_variance", None),
])
def test_wrong_type(tmp_path, key, value):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_write(tmp_path, {key: value}))
    assert err.value.key == key and key in str(err.value)


@pytest.mark.parametrize("key,value", [
    ("dt", 0.0), ("dt", -1.0),
    ("uav.speed", 0.0), ("uav.speed", -10.0),
    ("steps", 0), ("steps", -5),
    ("uav.turn_limit", 0.0), ("uav.turn_limit", -0.1), ("uav.turn_limit", math.pi + 1e-9), ("uav.turn_limit", 4.0),
    ("measurement.doppler_variance", 0.0),
    ("filter.initial_covariance_diag", [100.0, 0.0, 25.0, 25.0]),
    ("controller", "greedy"),
    ("dt", float("nan")),
])
def test_out_of_range(tmp_path, key, value):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_write(tmp_path, {key: value}))
    assert err.value.key == key and key in str(err.value)


def test_turn_limit_of_exactly_pi_is_allowed(tmp_path):
    assert load_scenario(_write(tmp_path, {"uav.turn_limit": math.pi})).turn_limit == math.pi


def test_zero_uavs(tmp_path):
    path = _write(tmp_path, {"uav.initial_x": [], "uav.initial_y": [], "uav.initial_heading": []})
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert err.value.key == "uav.initial_x" and "uav.initial_x" in str(err.value)


def test_per_uav_lists_must_agree(tmp_path):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_write(tmp_path, {"uav.initial_y": [250.0, 200.0, 0.0]}))
    assert err.value.key == "uav.initial_y"
    three = load_scenario(_write(tmp_path, {"uav.initial_x": [1.0, 2.0, 3.0], "uav.initial_y": [0.0, 0.0, 0.0],
                                            "uav.initial_heading": [0.0, 0.1, 0.2]}))
    assert three.n_uavs == 3 and three.measurement_variances.shape == (6,)


def test_unreadable_or_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path)                       # a directory
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**: {ros__parameters: {dt: [1.0}\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    bad.write_text("dt: 1.0\n")
    with pytest.raises(ScenarioError, match="ros__parameters"):
        load_scenario(bad)
