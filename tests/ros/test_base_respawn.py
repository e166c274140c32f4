"""A base station that comes back (``--respawn``): killed mid-run it resumes from its checkpoint (lockstep:
every step's estimate, equal to the fault-free run; realtime: the outage's steps without commands, the
filter consistent after it), killed during start-up it starts afresh."""

from __future__ import annotations

import numpy as np

from .helpers import KillOnStart, assert_equals_offline, bag_estimates, run_system, summary


def test_a_base_killed_mid_run_resumes_from_its_checkpoint_and_lockstep_loses_no_step(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--steps", "80", "--seed", "3", "--respawn", "--kill", "base_station@40")
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["base_station"]["restarts"] == 1, s["nodes"]
    (outage,) = s["base_outages"]
    assert outage["died_after_step"] >= 40 and outage["recovered_s"] > 0 and outage["warm_spare"], outage
    assert outage["steps_without_commands"] == 0
    # the UAVs' history of the steps the checkpoint holds is not counted again, whenever it arrives
    assert s["late_measurements"] == 0 and s["missing_measurements"] == 0, s
    died = [f for f in s["faults"] if f["kind"] == "node_died"]
    assert died and "resuming from its checkpoint" in died[0]["action"], died
    assert "resumed after step 40" in (out / "logs" / "base_station.log").read_text()
    assert_equals_offline(out, 80)      # the restored filter goes on as the one that died would have


def test_a_base_killed_during_start_up_starts_afresh_and_the_run_equals_offline(ros_env, tmp_path):
    out = tmp_path / "run"
    killer = KillOnStart(out, "uavtrack_base.node")
    proc = run_system(ros_env, out, "--steps", "40", "--seed", "2", "--respawn")
    pid = killer.join()
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["base_station"]["restarts"] == 1
    (died,) = [f for f in s["faults"] if f["kind"] == "node_died"]
    assert died["pid"] == pid and died["during_startup"] and "starting afresh" in died["action"]
    assert_equals_offline(out, 40)


def test_a_realtime_base_outage_costs_its_steps_commands_and_the_filter_stays_consistent(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "150", "--respawn",
                      "--kill", "base_station@40", timeout=180)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"], s["reason"]
    (outage,) = s["base_outages"]
    assert outage["steps_without_commands"] > 0 and outage["recovered_s"] > 0, outage
    assert outage["nees_after_outage"] is not None and outage["nees_after_outage"] < 20.0, outage
    assert s["fault_counts"].get("command_loss", 0) >= 1, s["fault_counts"]      # the UAVs orbited meanwhile
    estimates = bag_estimates(out)
    missing = [k for k in range(151) if k not in estimates]
    assert missing and min(missing) > 40 and len(missing) == outage["steps_without_commands"], missing
    assert np.all(np.isfinite(np.array([estimates[k] for k in sorted(estimates)])))
