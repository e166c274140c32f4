"""run_system with ``--architecture decentralized``: the sim and a member per UAV, no base station; the
summary's figures, the bag and its analysis equal the offline team of the same seed; a member killed
mid-run leaves the others tracking, and with ``--respawn`` it rejoins from a neighbour's estimate; in
realtime the team goes on at each step's deadline; what the team's graph does not run is refused before
anything starts."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from .helpers import RUN_SYSTEM, run_system, summary


def team_params(tmp_path, n: int, **keys):
    from uavtrack_core.scenario import load_scenario, with_formation, write_params_file

    scenario = with_formation(load_scenario(**{"team.architecture": "decentralized", **keys}), n)
    return scenario, write_params_file(scenario, tmp_path / "team.yaml")


def bag_team_estimates(out, n: int) -> dict[tuple[int, int], np.ndarray]:
    """(step, UAV index) -> that UAV's own estimate, from the run's bag."""
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    names = {f"/uav{i + 1}/estimate": i for i in range(n)}
    estimates = {}
    for m in read_bag(out / "bag", topics=sorted(names)):
        state, _blocks, k = conversions.estimate_from_message(m.message, 1.0)
        estimates[(k, names[m.topic])] = state
    return estimates


def test_a_lossy_ring_run_equals_the_offline_team_in_its_summary_bag_and_analysis(ros_env, tmp_path):
    from uavtrack_core.decentralized.metrics import team_summary
    from uavtrack_core.decentralized.simulation import simulate_team
    from uavtrack_tools.run.analyze import analyze_bag

    steps, n = 30, 4
    scenario, params = team_params(tmp_path, n, **{"steps": steps, "team.links": "ring",
                                                   "faults.link_loss_probability": 0.2})
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(params), timeout=240)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["architecture"] == "decentralized" and s["links"] == "ring"
    assert sorted(s["nodes"]) == ["sim"] + [f"uav{i}" for i in range(1, n + 1)]      # no base station
    offline = simulate_team(scenario)
    expected = team_summary(offline, scenario)
    assert sum(c.late for c in offline.counts) > 0               # the run fused records late
    for key in ("position_rmse", "per_uav_position_rmse", "per_uav_nees_mean", "estimate_spread_mean",
                "final_position_error", "diverged", "links_heard_fraction"):
        assert s[key] == expected[key], (key, s[key], expected[key])
    assert s["per_uav_fused"] == expected["fused"] and s["per_uav_fused_late"] == expected["fused_late"]
    assert s["peer_payload_bytes_per_step"] == expected["bytes_per_step"]
    assert s["peer_messages_per_step"] == expected["messages_per_step"]
    assert s["peer_bytes_per_step"] > s["peer_payload_bytes_per_step"]     # the messages' own fields on top
    estimates = bag_team_estimates(out, n)
    assert sorted(estimates) == sorted((k, i) for k in range(steps + 1) for i in range(n))
    for (k, i), state in estimates.items():
        assert np.array_equal(state, offline.estimates[k, i]), (k, i)
    analysis = analyze_bag(out / "bag")
    for key in ("position_rmse", "per_uav_position_rmse", "per_uav_nees_mean", "peer_bytes_per_step"):
        assert analysis.figures[key] == s[key], key


def test_a_member_killed_mid_run_respawns_and_rejoins_from_a_neighbours_estimate(ros_env, tmp_path):
    steps, n = 36, 4
    _, params = team_params(tmp_path, n, **{"steps": steps, "team.links": "ring", "system.step_timeout": 2.0})
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(params), "--respawn", "--kill", "uav2@15", timeout=300)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["uav2"]["restarts"] == 1, s["nodes"]
    assert any(f["kind"] == "node_died" and f["node"] == "uav2" and "respawned" in f["action"] for f in s["faults"])
    log = (out / "logs" / "uav2.log").read_text()
    assert "rejoins the team after step" in log and "a neighbour" in log, log[-2000:]
    rejoined = int(log.split("rejoins the team after step ")[1].split()[0])
    assert rejoined >= 15
    estimates = bag_team_estimates(out, n)
    assert all((k, 1) in estimates for k in range(rejoined, steps + 1))     # it tracks to the end again
    assert all((k, i) in estimates for k in range(steps + 1) for i in (0, 2, 3))
    rmse = s["per_uav_position_rmse"]
    assert all(np.isfinite(rmse)) and rmse[1] < 3.0 * min(rmse[0], rmse[2], rmse[3]), rmse
    assert not s["diverged"]


def test_without_respawn_the_others_track_to_the_end(ros_env, tmp_path):
    steps, n = 30, 3
    _, params = team_params(tmp_path, n, **{"steps": steps, "system.step_timeout": 1.0})
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--config", str(params), "--kill", "uav3@12", timeout=240)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == steps
    assert s["estimates_missing"] == {"uav3": steps - 12}
    assert any(f["node"] == "uav3" and f["action"] == "tracking with the remaining UAVs" for f in s["faults"])
    assert not s["diverged"]


def test_a_realtime_team_goes_on_at_each_deadline_and_fuses_what_comes_late(ros_env, tmp_path):
    """Realtime at 10 steps per second: a step's phases wait for the peers until half the step has passed
    (system.deadline_fraction); what misses it is counted and its records are fused late. Every UAV closes
    every step and stays consistent."""
    steps, n = 80, 3
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--architecture", "decentralized", "--uavs", str(n), "--steps", str(steps),
                      "--mode", "realtime", "--rate", "10", timeout=240)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == steps and s["mode"] == "realtime"
    assert s["estimates_missing"] == {}                       # every UAV closed every step
    assert not s["diverged"] and all(2.0 < v < 8.0 for v in s["per_uav_nees_mean"]), s["per_uav_nees_mean"]
    for missed, late in zip(s["per_uav_missed"], s["per_uav_fused_late"]):
        assert late > 0 if missed > 0 else late == 0, (s["per_uav_missed"], s["per_uav_fused_late"])
    assert s["per_uav_stale"] == [0] * n and all(isinstance(v, int) for v in s["per_uav_behind_steps"])


@pytest.mark.parametrize(("arguments", "named"), [
    (["--uav-processes", "1"], "--uav-processes 1"),
    (["--secure"], "--secure"),
    (["--controller", "random"], "controller"),
    (["--uavs", "3", "--targets", "2"], "team.architecture"),
], ids=["fleet-process", "secure", "controller", "many-targets"])
def test_what_a_team_does_not_run_is_refused_before_anything_starts(tmp_path, arguments, named):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, str(RUN_SYSTEM), "--architecture", "decentralized", "--out", str(out),
                           *arguments], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and named in proc.stderr, proc.stderr
    assert not out.exists()
