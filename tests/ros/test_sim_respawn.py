"""A sim that comes back (``--respawn``): killed mid-run it resumes from its checkpoint (truth, step and the
truth stream's state): lockstep loses no step and equals the fault-free offline run bit for bit; realtime
counts the steps it missed (``sim_outages``) and completes."""

from __future__ import annotations

import numpy as np

from .helpers import bag_estimates, offline_estimates, run_system, summary


def bag_truths(out) -> dict[int, list[np.ndarray]]:
    """step -> every truth the bag holds of it (a resumed sim publishes its checkpoint's step again)."""
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    truths: dict[int, list[np.ndarray]] = {}
    for m in read_bag(out / "bag", topics=["/target/truth"]):
        state, k = conversions.truth_from_message(m.message, 1.0)
        truths.setdefault(k, []).append(state)
    return truths


def test_a_sim_killed_mid_run_resumes_and_lockstep_equals_offline_bit_for_bit(ros_env, tmp_path):
    from uavtrack_core.scenario import load_scenario
    from uavtrack_core.simulation import simulate

    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--steps", "80", "--seed", "3", "--respawn", "--kill", "sim@40", timeout=240)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"] and s["nodes"]["sim"]["restarts"] == 1, s["nodes"]
    (outage,) = s["sim_outages"]
    assert outage["died_after_step"] >= 40 and outage["recovered_s"] > 0 and outage["steps_missed"] == 0, outage
    assert outage["warm_spare"], outage             # the process that came back was started ahead
    assert "resumed after step 40" in (out / "logs" / "sim.log").read_text()
    est = bag_estimates(out)
    assert sorted(est) == list(range(81))
    assert np.array_equal(np.array([est[k] for k in range(81)]), offline_estimates(out))
    truth = simulate(load_scenario(out / "params.yaml")).truth
    truths = bag_truths(out)
    assert len(truths[40]) == 2                         # step 40 again, from the checkpoint
    assert all(np.array_equal(t, truth[k]) for k, states in truths.items() for t in states)


def test_a_realtime_sim_outage_counts_the_steps_it_missed(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "150", "--respawn",
                      "--kill", "sim@40", timeout=240)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert s["complete"], s["reason"]
    (outage,) = s["sim_outages"]
    assert outage["steps_missed"] > 0 and outage["recovered_s"] > 0, outage
    truths = bag_truths(out)
    missing = [k for k in range(151) if k not in truths]
    assert missing and min(missing) > 40 and len(missing) == outage["steps_missed"], missing
    assert max(truths) == 150 and len(bag_estimates(out)) > 100       # it went on to the end, tracking
    from uavtrack_core.scenario import load_scenario
    from uavtrack_core.simulation import simulate

    truth = simulate(load_scenario(out / "params.yaml"), steps=150).truth   # the missed steps were drawn
    assert all(np.array_equal(t, truth[k]) for k, states in truths.items() for t in states)
