"""The decentralized team: equal to the centralized EKF under full links, each record fused once, late
records by exact re-filtering, links and losses, best responses, the scenario keys."""

from __future__ import annotations

import numpy as np
import pytest

from uavtrack_core.agents import Tracker
from uavtrack_core.controller_registry import TEAM_CONTROLLERS
from uavtrack_core.decentralized.fusion import Fusion, Record
from uavtrack_core.decentralized.links import LinkLoss, adjacency
from uavtrack_core.decentralized.metrics import team_summary
from uavtrack_core.decentralized.planning import Intent, Planner, respond
from uavtrack_core.decentralized.simulation import simulate_team
from uavtrack_core.objectives import PROBLEMS
from uavtrack_core.scenario import ScenarioError, formation_parameters, load_scenario
from uavtrack_core.simulation import simulate

DECENTRALIZED = {"team.architecture": "decentralized"}


def team(n: int = 2, **keys):
    """The decentralized paper scenario flown by n UAVs (the default formation unless n = 2), with ``keys``."""
    scenario = load_scenario(**DECENTRALIZED)
    formation = {} if n == scenario.n_uavs else formation_parameters(n)
    return scenario.with_parameters(**formation, **keys)


def records_of(run, k: int, senders) -> list[Record]:
    """Step k's records of a centralized run (what each UAV measured there)."""
    n = run.uav_positions.shape[1]
    return [Record(i, k, float(run.measurements[k, i]), float(run.measurements[k, n + i]),
                   float(run.uav_positions[k, i, 0]), float(run.uav_positions[k, i, 1]),
                   float(run.uav_headings[k, i])) for i in senders]


@pytest.mark.parametrize("n", [2, 4])
def test_full_links_same_headings_every_uav_equals_the_centralized_ekf(n):
    scenario = team(n, controller="none")
    central = simulate(scenario, steps=200)
    run = simulate_team(scenario, steps=200)
    assert run.estimates.shape == (201, n, 4)
    for i in range(n):
        np.testing.assert_allclose(run.estimates[:, i], central.estimate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.covariances[:, i], central.covariance, rtol=0, atol=1e-9)
    assert all(c.fused == 200 * n and c.duplicates == c.late == c.stale == 0 for c in run.counts)


def test_full_links_osa_every_uav_holds_one_estimate_and_tracks():
    scenario = team(4, controller="osa")
    run = simulate_team(scenario, steps=150)
    for i in range(1, 4):
        np.testing.assert_array_equal(run.estimates[:, i], run.estimates[:, 0])
    summary = team_summary(run, scenario)
    central = np.sqrt(np.mean(simulate(scenario, steps=150).position_errors()[1:] ** 2))
    assert summary["position_rmse"] < 1.5 * central
    assert summary["estimate_spread_mean"] == 0.0


def test_a_record_relayed_twice_is_fused_once():
    scenario = team(3, controller="none")
    central = simulate(scenario, steps=3)
    once, twice = Fusion(scenario, 0, 0), Fusion(scenario, 0, 0)
    for k in (1, 2, 3):
        records = records_of(central, k, range(3))
        once.advance(k, records)
        # UAV 1's record arrives directly and again relayed by UAV 2; the step after, a third time
        again = records_of(central, k - 1, [1]) if k > 1 else []
        twice.advance(k, records + records_of(central, k, [1]) + again)
        np.testing.assert_array_equal(twice.state, once.state)
        np.testing.assert_array_equal(twice.covariance, once.covariance)
    assert twice.counts.fused == once.counts.fused == 9
    assert twice.counts.duplicates == 5 and once.counts.duplicates == 0


def test_a_late_record_refilters_to_the_estimate_it_would_have_given_in_time():
    scenario = team(3, controller="none")
    central = simulate(scenario, steps=4)
    in_time, late = Fusion(scenario, 0, 0), Fusion(scenario, 0, 0)
    for k in (1, 2, 3, 4):
        in_time.advance(k, records_of(central, k, range(3)))
        senders = [0, 1] if k == 2 else range(3)           # UAV 2's record of step 2 arrives at step 4
        late.advance(k, records_of(central, k, senders) + (records_of(central, 2, [2]) if k == 4 else []))
        if k in (2, 3):
            assert not np.array_equal(late.state, in_time.state)
    np.testing.assert_allclose(late.state, in_time.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(late.covariance, in_time.covariance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(in_time.state, central.estimate[4], rtol=0, atol=1e-9)
    assert late.counts.late == 1 and late.counts.refiltered_steps == 2


def test_a_record_older_than_the_history_is_dropped_and_counted():
    scenario = team(2, controller="none", **{"team.history_steps": 2})
    central = simulate(scenario, steps=5)
    fusion, alone = Fusion(scenario, 0, 0), Fusion(scenario, 0, 0)
    for k in range(1, 6):
        old = records_of(central, 1, [1]) if k == 5 else []
        fusion.advance(k, records_of(central, k, [0]) + old)
        alone.advance(k, records_of(central, k, [0]))
    np.testing.assert_array_equal(fusion.state, alone.state)
    assert fusion.counts.stale == 1 and fusion.counts.fused == 5
    with pytest.raises(ValueError, match="step 7 closed after step 5"):
        fusion.advance(7, [])


def test_a_ring_relays_every_record_and_its_settled_estimates_equal_the_centralized_ekf():
    scenario = team(4, controller="none", **{"team.links": "ring", "team.history_steps": 4})
    central = simulate(scenario, steps=60)
    run = simulate_team(scenario, steps=60)
    for i in range(4):
        np.testing.assert_allclose(run.settled[:57, i], central.estimate[:57], rtol=0, atol=1e-9)
        assert np.all(np.isnan(run.settled[57:, i]))
    # UAV i hears i +- 1 only: its estimate of the step lacks the opposite UAV's record until relayed
    assert not np.allclose(run.estimates[1:, 0], central.estimate[1:], rtol=0, atol=1e-6)
    assert all(c.late == 59 and c.stale == 0 and c.fused == 4 * 60 - 1 for c in run.counts)
    assert np.all(run.heard[1:, 0] == [False, True, False, True])


def test_relay_rounds_bring_a_rings_step_to_everyone_within_the_step():
    scenario = team(8, controller="none", **{"team.links": "ring", "team.relay_rounds": 4})
    central = simulate(scenario, steps=40)
    run = simulate_team(scenario, steps=40)
    for i in range(8):
        np.testing.assert_allclose(run.estimates[:, i], central.estimate, rtol=0, atol=1e-9)
    assert all(c.late == 0 and c.fused == 8 * 40 for c in run.counts)
    assert np.all(run.messages[1:] == 8 * 4 + 8 * 2)
    one_hop = simulate_team(scenario.with_parameters(**{"team.relay_rounds": 1}), steps=40)
    assert all(c.late > 0 for c in one_hop.counts)       # the same records, a step per hop


def test_links_full_ring_and_range():
    positions = np.array([[0.0, 0.0], [500.0, 0.0], [1400.0, 0.0], [0.0, 1000.0], [0.0, 1000.5]])
    np.testing.assert_array_equal(adjacency("full", positions, 1.0), ~np.eye(5, dtype=bool))
    ring = adjacency("ring", positions, 1.0)
    assert [np.flatnonzero(row).tolist() for row in ring] == [[1, 4], [0, 2], [1, 3], [2, 4], [0, 3]]
    near = adjacency("range", positions, 1000.0)
    assert [np.flatnonzero(row).tolist() for row in near] == [[1, 3], [0, 2], [1], [0, 4], [3]]
    assert not adjacency("ring", positions[:1], 1.0).any()


def test_link_loss_draws_from_the_receivers_stream():
    draws = np.array([LinkLoss(0.3, 5, 2, 4).lost() for _ in range(1)])
    again = np.array([LinkLoss(0.3, 5, 2, 4).lost() for _ in range(1)])
    np.testing.assert_array_equal(draws, again)
    loss = LinkLoss(0.3, 5, 2, 4)
    rate = np.mean([loss.lost() for _ in range(3000)])
    assert 0.27 < rate < 0.33
    assert not np.any([LinkLoss(0.0, 5, 2, 4).lost() for _ in range(100)])
    assert np.all([LinkLoss(1.0, 5, 2, 4).lost() for _ in range(100)])


def test_a_uav_that_hears_nobody_filters_its_own_measurements():
    scenario = team(3, controller="none", **{"faults.link_loss_probability": 1.0})
    central = simulate(scenario, steps=80)
    run = simulate_team(scenario, steps=80)
    assert not run.heard.any()
    for i in range(3):
        alone = Tracker(scenario, "none", scenario.seed)
        for k in range(1, 81):
            alone.plan(central.uav_positions[k - 1], central.uav_headings[k - 1])
            alone.update(central.measurements[k], central.uav_positions[k], central.uav_headings[k], used=[i])
            np.testing.assert_allclose(run.estimates[k, i], alone.state, rtol=0, atol=1e-6)
        assert run.counts[i].fused == 80


def test_loss_makes_the_team_relay_and_fuse_late():
    scenario = team(4, controller="none", **{"faults.link_loss_probability": 0.3})
    run = simulate_team(scenario, steps=100)
    assert 0.6 < team_summary(run, scenario)["links_heard_fraction"] < 0.8
    assert all(c.late > 0 and c.duplicates > 0 for c in run.counts)
    lossless = simulate_team(team(4, controller="none"), steps=100)
    assert np.all(lossless.records_sent[1:] == 4) and run.records_sent[1] == 4 and np.all(run.records_sent[2:] > 4)


@pytest.mark.parametrize("objective", ["osa", "mem"])
def test_the_best_response_at_the_folded_covariance_is_the_team_objective(objective):
    scenario = team(3, controller=objective)
    planner = Planner(scenario)
    rng = np.random.default_rng(3)
    state = np.array([900.0, -800.0, -14.0, 16.0])
    cov = np.diag([60.0, 70.0, 9.0, 8.0])
    previous = np.array([[250.0, 250.0], [-300.0, 100.0], [100.0, -400.0]])
    others = [Intent(j, 1, 0, *previous[j], h) for j, h in ((1, 0.4), (2, -2.0))]
    folded = planner.folded_covariance(state, cov, others)
    variances = scenario.measurement_variances
    full = PROBLEMS[objective](state, cov, previous, scenario.uav_speed, scenario.dt, variances,
                               scenario.transition, scenario.process_noise)
    one = PROBLEMS[objective](state, folded, previous[:1], scenario.uav_speed, scenario.dt,
                              planner.pair_variances, scenario.transition, scenario.process_noise)
    psi = rng.uniform(-np.pi, np.pi, 5)
    team_costs = full.cost(np.column_stack([psi, np.full(5, 0.4), np.full(5, -2.0)]))
    own_costs = one.cost(psi[:, None])
    # OSA: equal; MEM: equal up to the others' log det S_O, the same for every psi
    offset = team_costs - own_costs
    np.testing.assert_allclose(offset, offset[0] if objective == "mem" else 0.0, rtol=0, atol=1e-7)
    headings, _ = planner.best_responses(state[None], folded[None], previous[:1], np.array([0.9]))
    assert abs(headings[0] - 0.9) <= scenario.turn_limit + 1e-12
    assert np.all(one.cost(headings[:, None]) <= one.cost(np.array([[0.9]])))


@pytest.mark.parametrize("objective", ["osa", "mem"])
def test_stacked_best_responses_equal_each_uavs_own(objective):
    """The offline team plans every UAV in one stacked search, a member node its own: the same headings."""
    scenario = team(4, controller=objective)
    planner = Planner(scenario)
    rng = np.random.default_rng(11)
    states = np.array([900.0, -800.0, -14.0, 16.0]) + rng.normal(0.0, 20.0, (4, 4))
    covariances = np.array([np.diag(rng.uniform(5.0, 80.0, 4)) for _ in range(4)])
    positions, held = scenario.uav_initial_positions, scenario.uav_initial_headings
    known = [{j: Intent(j, 1, 1, *positions[j], float(held[j]) + 0.2) for j in range(4) if j != i} for i in range(4)]
    folded = np.array([planner.folded_covariance(states[i], covariances[i], [known[i][j] for j in sorted(known[i])])
                       for i in range(4)])
    stacked, _ = planner.best_responses(states, folded, positions, held)
    alone = [respond(planner, states[i], covariances[i], positions[i], held[i], known[i]) for i in range(4)]
    assert stacked.tolist() == alone
    assert not np.array_equal(stacked, held)


@pytest.mark.parametrize("key, value", [("team.architecture", "star"), ("team.links", "mesh"),
                                        ("team.comm_range", 0.0), ("team.best_response_rounds", 0),
                                        ("team.history_steps", 0), ("team.relay_rounds", 0),
                                        ("faults.link_loss_probability", 1.5), ("team.catch_up", "yes"),
                                        ("faults.link_outage_uav", -1), ("faults.link_outage_steps", -2)])
def test_bad_team_values_name_the_key(key, value):
    with pytest.raises(ScenarioError) as caught:
        load_scenario(**{key: value})
    assert caught.value.key == key and key in str(caught.value)


def test_a_uav_whose_links_all_drop_tracks_alone_and_rejoins_the_teams_estimate_when_they_come_back():
    """UAV 3 of 4 hears nobody and nobody hears it in steps 20..27 (8 steps, within the history of 10): it
    filters its own measurements meanwhile; at step 28 both sides resend what the other missed (catch-up),
    so every UAV fuses the same records again and their estimates are equal from then on. Without
    catch-up the estimates stay apart."""
    keys = {"steps": 40, "faults.link_outage_uav": 3, "faults.link_outage_start": 20, "faults.link_outage_steps": 8}
    run = simulate_team(team(4, **keys))
    assert not run.heard[20:28, 2].any() and not run.heard[20:28, :, 2].any() and run.heard[28, 2, [0, 1, 3]].all()
    assert all(run.fused[k, 2] == 1 for k in range(20, 28))             # its own record only
    spread = np.abs(run.estimates - run.estimates[:, :1]).max(axis=(1, 2))
    assert spread[:20].max() == 0.0 and spread[27] > 0.0
    np.testing.assert_allclose(run.estimates[28:], np.repeat(run.estimates[28:, :1], 4, axis=1), rtol=0, atol=1e-9)
    assert run.counts[2].late >= 3 * 8 and run.records_sent[28] > run.records_sent[29]
    alone = simulate_team(team(4, **keys, **{"team.catch_up": False}))
    assert np.abs(alone.estimates[28:] - alone.estimates[28:, :1]).max() > 1e-3
    assert np.array_equal(alone.estimates[:28], run.estimates[:28])      # the same run up to the catch-up


def test_an_outage_names_a_uav_of_the_team():
    with pytest.raises(ScenarioError) as caught:
        team(2, **{"faults.link_outage_uav": 3})
    assert caught.value.key == "faults.link_outage_uav"


def test_decentralized_refuses_other_controllers_and_many_targets():
    with pytest.raises(ScenarioError) as caught:
        load_scenario(**DECENTRALIZED, controller="osa-rh")
    assert caught.value.key == "controller"
    with pytest.raises(ScenarioError) as caught:
        load_scenario(**DECENTRALIZED, controller=TEAM_CONTROLLERS[0], **{"measurement.detection_probability": 0.9})
    assert caught.value.key == "team.architecture"


def test_centralized_runs_ignore_the_team_keys():
    plain = simulate(load_scenario(), "osa", steps=50)
    keyed = simulate(load_scenario(**{"team.links": "ring", "team.best_response_rounds": 5,
                                      "faults.link_loss_probability": 0.5}), "osa", steps=50)
    np.testing.assert_array_equal(plain.estimate, keyed.estimate)
    np.testing.assert_array_equal(plain.uav_headings, keyed.uav_headings)


def test_simulate_py_runs_the_team_and_refuses_bad_values(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[3] / "scripts" / "simulate.py"
    out = tmp_path / "figures.json"
    ok = subprocess.run([sys.executable, str(script), "--architecture", "decentralized", "--links", "ring",
                         "--uavs", "4", "--steps", "30", "--json", str(out)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    scenario = team(4, steps=30, **{"team.links": "ring"})
    assert json.loads(out.read_text()) == json.loads(json.dumps(team_summary(simulate_team(scenario), scenario)))
    bad = subprocess.run([sys.executable, str(script), "--links", "star"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "'team.links'" in bad.stderr
