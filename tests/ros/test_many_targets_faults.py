"""Many targets under faults: a base killed mid-run with ``--respawn`` resumes from its checkpoint of the track
table (ids, states, covariances, hit and miss histories, the next id) and the lockstep run's tracks equal the
fault-free offline ``simulate_multi`` bit for bit; ``faults.*`` apply to a UAV's echo list as to a measurement."""

from __future__ import annotations

import numpy as np
from tests.ros.helpers import run_system, summary

from uavtrack_msgs_py import clouds, topics

STEPS = 60


def test_a_many_targets_base_killed_mid_run_resumes_and_equals_offline(ros_env, tmp_path):
    from uavtrack_core.multitarget.simulation import simulate_multi
    from uavtrack_core.scenario import load_scenario
    from uavtrack_tools.bag import iter_raw_messages

    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--targets", "3", "--uavs", "4", "--detection-probability", "0.9",
                      "--clutter-rate", "2", "--steps", str(STEPS), "--seed", "2", "--respawn",
                      "--kill", "base_station@30", timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["base_station"]["restarts"] == 1, s["nodes"]
    (outage,) = s["base_outages"]
    assert outage["died_after_step"] >= 30 and outage["steps_without_commands"] == 0, outage
    recorded = {}
    for m in iter_raw_messages(out / "bag", topics=[topics.TARGETS_TRACKS]):
        t = clouds.tracks_from_cdr(m.message, 1.0)
        recorded[t.step] = t                     # step 30 twice (the resumed base publishes it again): the later
    assert sorted(recorded) == list(range(STEPS + 1))
    offline = simulate_multi(load_scenario(out / "params.yaml"))
    upper = np.triu_indices(4)                   # the message carries the upper triangle
    for k, expected in enumerate(offline.tracks):
        got = recorded[k]
        assert np.array_equal(got.ids, expected.ids), k
        assert np.array_equal(got.states, expected.states), k
        assert np.array_equal(got.confirmed, expected.confirmed), k
        assert np.array_equal(got.covariances[:, upper[0], upper[1]], expected.covariances[:, upper[0], upper[1]]), k
    assert any(k > 30 and len(t.ids) for k, t in recorded.items())


def test_a_many_targets_sim_killed_mid_run_resumes_and_equals_offline(ros_env, tmp_path):
    """The sim's checkpoint of every target (truth, stream, the step; births and deaths by the scenario's steps):
    a sim killed mid-run comes back, every truth it publishes is the offline run's and so are the tracks."""
    from uavtrack_core.multitarget.simulation import simulate_multi
    from uavtrack_core.scenario import load_scenario, with_targets, write_params_file
    from uavtrack_tools.bag import iter_raw_messages

    out = tmp_path / "run"
    # target 2 appears after the kill and target 0 is gone before the end: a birth and a death after the resume
    config = write_params_file(with_targets(load_scenario(), 3).with_parameters(
        **{"target.appear_step": [0, 0, 40], "target.disappear_step": [50, -1, -1]}), tmp_path / "targets.yaml")
    proc = run_system(ros_env, out, "--config", str(config), "--uavs", "4", "--detection-probability", "0.9",
                      "--clutter-rate", "2", "--steps", str(STEPS), "--seed", "2", "--respawn", "--kill", "sim@30",
                      timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["sim"]["restarts"] == 1, s["nodes"]
    (outage,) = s["sim_outages"]
    assert outage["died_after_step"] >= 30 and outage["steps_missed"] == 0, outage
    assert "resumed after step 30" in (out / "logs" / "sim.log").read_text()
    offline = simulate_multi(load_scenario(out / "params.yaml"))
    truths: dict[int, list] = {}
    for m in iter_raw_messages(out / "bag", topics=[topics.TARGETS_TRUTH]):
        ids, states, k = clouds.targets_truth_from_cdr(m.message, 1.0)
        truths.setdefault(k, []).append((ids, states))
    assert sorted(truths) == list(range(STEPS + 1)) and len(truths[30]) == 2      # step 30 again, from the checkpoint
    for k, published in truths.items():
        for ids, states in published:
            assert np.array_equal(ids, offline.truth_ids[k]) and np.array_equal(states, offline.truth_states[k]), k
    assert list(truths[45][0][0]) == [0, 1, 2] and list(truths[55][0][0]) == [1, 2]
    recorded = {}
    for m in iter_raw_messages(out / "bag", topics=[topics.TARGETS_TRACKS]):
        t = clouds.tracks_from_cdr(m.message, 1.0)
        recorded[t.step] = t
    assert sorted(recorded) == list(range(STEPS + 1))
    for k, expected in enumerate(offline.tracks):
        assert np.array_equal(recorded[k].ids, expected.ids), k
        assert np.array_equal(recorded[k].states, expected.states), k


def test_faults_apply_to_echoes_as_to_a_measurement(ros_env, tmp_path):
    from uavtrack_core.scenario import load_scenario
    from uavtrack_uav.faults import planned_faults

    config = tmp_path / "faults.yaml"
    config.write_text("/**:\n  ros__parameters:\n    faults:\n      nan_probability: 0.1\n"
                      "      dropout_probability: 0.05\n    system:\n      step_timeout: 0.5\n")
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(config), "--targets", "2", "--uavs", "3", "--steps", "60",
                      timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    sc = load_scenario(out / "params.yaml")
    std = np.sqrt([sc.delay_variance, sc.doppler_variance])
    planned = [planned_faults(sc.faults, std, sc.seed, i, 60) for i in range(sc.n_uavs)]
    nans = sum(kind == "nan" for plan in planned for kind in plan.values())
    dropouts = sum(kind == "dropout" for plan in planned for kind in plan.values())
    assert nans >= 5 and dropouts >= 2
    counts = s["fault_counts"]
    assert counts["injected_nan"] == nans and counts["injected_dropout"] == dropouts, counts
    assert counts["nonfinite_input"] == nans, counts           # each NaN list dropped whole at the boundary
    assert s["complete"]
