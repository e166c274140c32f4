"""Many targets in the core: the single-target case number for number, bad values, the team gradient,
the joint association against the per-UAV one, births, and short runs of the tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavtrack_core.agents import clean_measurement
from uavtrack_core.multitarget import association
from uavtrack_core.multitarget.initiation import pair_candidates
from uavtrack_core.multitarget.simulation import simulate_multi, summary
from uavtrack_core.multitarget.team import TeamController, TeamProblem
from uavtrack_core.scenario import ScenarioError, load_scenario, with_formation, with_targets
from uavtrack_core.simulation import simulate

SPARSE = {"measurement.detection_probability": 0.9, "measurement.clutter_rate": 2.0}


def team_scenario(**extra):
    return with_targets(with_formation(load_scenario(), 4), 3).with_parameters(**{**SPARSE, **extra})


@pytest.mark.parametrize("controller,seed", [("osa", 0), ("mem", 5), ("none", 2)])
def test_one_target_equals_the_single_target_run(controller, seed):
    sc = load_scenario()
    assert not sc.multi_target
    single = simulate(sc, controller=controller, seed=seed, steps=150)
    multi = simulate_multi(sc, controller=controller, seed=seed, steps=150)
    assert [t.ids.tolist() for t in multi.tracks] == [[0]] * 151
    assert np.array_equal(np.array([t.states[0] for t in multi.tracks]), single.estimate)
    assert np.array_equal(np.array([t.covariances[0] for t in multi.tracks]), single.covariance)
    assert np.array_equal(np.array(multi.uav_positions), single.uav_positions)
    assert np.array_equal(np.array([s[0] for s in multi.truth_states]), single.truth)


@pytest.mark.parametrize("key,value,needle", [
    ("measurement.clutter_rate", -1.0, "measurement.clutter_rate"),
    ("measurement.detection_probability", 0.0, "measurement.detection_probability"),
    ("measurement.detection_probability", 1.5, "measurement.detection_probability"),
    ("target.initial_state", [], "target.initial_state"),
    ("target.initial_state", [1.0, 2.0, 3.0, 4.0, 5.0], "target.initial_state"),
    ("target.appear_step", [0, 0], "target.appear_step"),
    ("tracker.confirm_hits", 9, "tracker.confirm_hits"),
    ("tracker.association", "mht", "tracker.association"),
    ("measurement.clutter_doppler_window", [5.0, -5.0], "measurement.clutter_doppler_window"),
])
def test_bad_values_name_their_key(key, value, needle):
    with pytest.raises(ScenarioError) as caught:
        load_scenario().with_parameters(**{key: value})
    assert caught.value.key == needle and needle in str(caught.value)


def test_controllers_are_checked_against_the_kind_of_run():
    with pytest.raises(ScenarioError, match="controller"):
        team_scenario(controller="osa-global")
    with pytest.raises(ScenarioError, match="nearest"):
        load_scenario(controller="nearest")
    assert team_scenario(controller="nearest").controller == "nearest"


def test_default_spread_and_target_count():
    sc = team_scenario()
    assert sc.n_targets == 3 and sc.multi_target
    xy = sc.targets.initial_states[:, :2]
    assert np.allclose(np.linalg.norm(xy, axis=1), math.hypot(1000.0, 1000.0))
    gaps = [np.linalg.norm(xy[i] - xy[j]) for i in range(3) for j in range(i + 1, 3)]
    assert min(gaps) > 2000.0
    assert np.array_equal(sc.targets.initial_states[0], load_scenario().target_initial_state)


@pytest.mark.parametrize("objective", ["osa", "mem"])
def test_team_gradient_matches_finite_differences(objective):
    sc = team_scenario()
    rng = np.random.default_rng(1)
    states = sc.targets.initial_states + rng.normal(0, 20, (3, 4))
    covs = np.array([np.diag([400.0, 300.0, 20.0, 30.0]) * (1 + k) for k in range(3)])
    controller = TeamController(objective, sc)
    inner = controller.single.implementation
    positions = sc.uav_initial_positions
    problem = TeamProblem(inner.problem(states, covs, np.broadcast_to(positions, (3, 4, 2))), [1.0, 0.25, 1.0])
    headings = sc.uav_initial_headings + rng.uniform(-0.4, 0.4, 4)
    cost, grad = problem.cost_and_gradient(headings)
    step = 1e-6
    numeric = np.array([(problem.cost_and_gradient(headings + step * e)[0]
                         - problem.cost_and_gradient(headings - step * e)[0]) / (2 * step) for e in np.eye(4)])
    assert np.allclose(grad, numeric, rtol=1e-5, atol=1e-7 * max(1.0, abs(cost)))


def test_team_controller_lowers_the_team_cost_within_the_turn_limit():
    sc = team_scenario()
    states = sc.targets.initial_states
    covs = np.array([np.diag([400.0, 400.0, 25.0, 25.0])] * 3)
    controller = TeamController("osa", sc)
    decision = controller.choose(states, covs, np.ones(3), sc.uav_initial_positions, sc.uav_initial_headings)
    turn = np.angle(np.exp(1j * (decision.headings - sc.uav_initial_headings)))
    assert np.all(np.abs(turn) <= sc.turn_limit + 1e-12)
    problem = TeamProblem(controller.single.implementation.problem(
        states, covs, np.broadcast_to(sc.uav_initial_positions, (3, 4, 2))), np.ones(3))
    assert decision.cost < problem.cost_and_gradient(sc.uav_initial_headings)[0]


def _two_close_targets(rng, sc):
    """Two targets 20 m apart, two tracks on them with a wide prediction, the noisy echoes of 2 UAVs."""
    centre = np.array([1500.0, -800.0])
    offset = rng.normal(0, 1, 2)
    offset *= 10.0 / np.linalg.norm(offset)
    truth = np.array([np.r_[centre + offset, -10.0, 10.0], np.r_[centre - offset, 10.0, -10.0]])
    predicted = truth + rng.normal(0, [20.0, 20.0, 3.0, 3.0], (2, 4))
    covs = np.array([np.diag([400.0, 400.0, 16.0, 16.0])] * 2)
    rx_pos = np.array([[300.0, 200.0], [2600.0, -2400.0]])
    rx_vel = np.array([[7.0, 7.0], [0.0, 10.0]])
    noise = np.sqrt([sc.delay_variance, sc.doppler_variance])
    echoes = [np.array([clean_measurement(t, rx_pos[i], rx_vel[i]) + noise * rng.standard_normal(2) for t in truth])
              for i in range(2)]
    return predicted, covs, echoes, rx_pos, rx_vel


def test_joint_association_is_never_worse_than_each_uav_alone():
    """Two close targets seen by two UAVs from different sides: the joint association's hypothesis has a
    joint cost (every track's stacked innovations against its full S) no higher than the per-UAV GNN's,
    and lower in some steps (where each UAV alone pairs the echoes crosswise into a ghost)."""
    sc = team_scenario()
    settings = association.Settings(18.42, 1.0, 1e-9, np.array([sc.delay_variance] * 2 + [sc.doppler_variance] * 2))
    miss = association.miss_cost(1.0)
    rng = np.random.default_rng(7)
    lower = 0
    for _ in range(200):
        predicted, covs, echoes, rx_pos, rx_vel = _two_close_targets(rng, sc)
        joint, _, _ = association.gnn(predicted, covs, echoes, rx_pos, rx_vel, settings)
        pred = association.predict_measurements(predicted, covs, rx_pos, rx_vel, settings.variances)
        alone = np.stack([association.assign(association.costs(
            *association.nis_and_logdet(pred.h[:, i], pred.innovation_covariance[:, i], echoes[i]),
            settings.gate, settings.log_pd, settings.log_density), miss) for i in range(2)], 1)
        costs = [sum(association._track_cost(t, tuple(hypothesis[t].tolist()), predicted, covs, echoes, pred,
                                             settings, miss) for t in range(2)) for hypothesis in (joint, alone)]
        assert costs[0] <= costs[1] + 1e-9
        lower += costs[0] < costs[1] - 1e-9
    assert lower >= 5


def test_two_uavs_echoes_fix_a_target():
    x = np.array([1000.0, -1000.0, -15.0, 15.0])
    pa, pb, ua, ub = np.array([250.0, 250.0]), np.array([-300.0, 100.0]), np.array([5.0, 5.0]), np.array([0.0, 10.0])
    states, pairs = pair_candidates(clean_measurement(x, pa, ua)[None], clean_measurement(x, pb, ub)[None],
                                    pa, pb, ua, ub, 100.0)
    assert np.min(np.linalg.norm(states - x, axis=1)) < 1e-6
    assert pairs.tolist() == [[0, 0]] * len(states)


@pytest.mark.parametrize("association_name", ["gnn", "jpda"])
def test_three_separated_targets_are_tracked(association_name):
    sc = team_scenario(**{"tracker.association": association_name})
    figures = summary(simulate_multi(sc, seed=3, steps=150), sc)
    assert figures["targets_tracked_fraction"] >= 0.99
    assert figures["track_swaps"] == 0 and figures["false_tracks"] == 0
    assert figures["gospa_over_known_association"] < 1.05


def test_tracks_born_from_echoes_are_confirmed_and_kept():
    sc = team_scenario(**{"tracker.initiation": "echoes"})
    run = simulate_multi(sc, seed=1, steps=80)
    assert run.tracks[0].ids.size == 0
    assert run.tracks[20].confirmed.sum() == 3
    figures = summary(run, sc)
    assert figures["targets_tracked_fraction"] >= 0.99 and figures["false_tracks"] == 0


def test_a_target_that_disappears_loses_its_track():
    sc = team_scenario(**{"target.disappear_step": [-1, 40, -1], "tracker.delete_misses": 5})
    run = simulate_multi(sc, seed=0, steps=70)
    assert run.truth_ids[41].tolist() == [0, 2]
    assert set(run.tracks[39].ids.tolist()) == {0, 1, 2}
    assert set(run.tracks[60].ids.tolist()) == {0, 2}


def test_overrides_are_validated_together():
    from uavtrack_core.scenario import with_overrides
    sc = with_overrides(load_scenario(), uavs=4, targets=3, controller="nearest")
    assert (sc.n_uavs, sc.n_targets, sc.controller) == (4, 3, "nearest")
    with pytest.raises(ScenarioError) as caught:
        with_overrides(load_scenario(), targets=0)
    assert caught.value.key == "targets" and "--targets" in str(caught.value)


def test_the_offline_command_line(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path
    script = Path(__file__).resolve().parents[3] / "scripts" / "simulate.py"
    out = tmp_path / "figures.json"
    ok = subprocess.run([sys.executable, str(script), "--targets", "2", "--uavs", "3", "--clutter-rate", "1",
                         "--detection-probability", "0.95", "--steps", "40", "--json", str(out)],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    figures = json.loads(out.read_text())
    assert figures["targets"] == 2 and {"gospa_mean", "ospa_mean", "targets_tracked_fraction", "false_tracks",
                                          "track_swaps", "gospa_over_known_association"} <= set(figures)
    bad = subprocess.run([sys.executable, str(script), "--detection-probability", "1.5", "--json",
                          str(tmp_path / "bad.json")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "measurement.detection_probability" in bad.stderr
    assert not (tmp_path / "bad.json").exists()


def test_jpda_clusters_give_the_full_enumeration():
    """JPDA's events per cluster of tracks that share gated echoes equal the enumeration of all tracks."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        tracks, echoes = int(rng.integers(2, 5)), int(rng.integers(0, 6))
        log_g = rng.normal(0.0, 2.0, (tracks, echoes))
        log_g[rng.random((tracks, echoes)) < 0.6] = -np.inf
        beta = association._events(log_g, -1.0)
        assert np.allclose(beta, association._cluster_events(log_g, -1.0))
        assert np.allclose(beta.sum(axis=1), 1.0)
