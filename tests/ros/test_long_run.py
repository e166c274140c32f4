"""A long lockstep run equals the offline run of its seed: no true measurement is dropped at the base's
boundary once the target has passed ``measurement.max_target_speed`` (seed 3 does after about 1,000
steps; its random-walk velocity has no bound, the boundary's speed is derived from it)."""

from __future__ import annotations

import numpy as np
from tests.ros.helpers import bag_estimates, offline_estimates, run_system, summary

STEPS, SEED = 3000, 3


def test_lockstep_equals_offline_at_3000_steps(ros_env, tmp_path):
    from uavtrack_core.agents import TargetTruth
    from uavtrack_core.scenario import load_scenario

    truth = TargetTruth(load_scenario(), SEED)
    assert max(np.hypot(*truth.step()[2:]) for _ in range(STEPS)) > 100.0     # past the declared speed
    out = tmp_path / "run"
    proc = run_system(ros_env, out, "--steps", str(STEPS), "--seed", str(SEED), timeout=900)
    assert proc.returncode == 0, proc.stderr
    s = summary(out)
    assert not [f for f in s["faults"] if f["kind"] == "impossible_range"]
    est = bag_estimates(out)
    assert sorted(est) == list(range(STEPS + 1))
    ros = np.array([est[k] for k in range(STEPS + 1)])
    assert np.array_equal(ros, offline_estimates(out))
