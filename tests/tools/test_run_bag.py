"""The bag of a run_system run: decoding, exact counts, equality with the offline simulation,
SIGINT, ``bag analyze`` against summary.json, and the CLI's introspection of a live run."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from conftest import progress_at_least, run_uavtrack, run_uavtrack_until
from uavtrack_core.scenario import load_scenario
from uavtrack_core.simulation import simulate
from uavtrack_msgs_py import conversions, diagnostics, topics
from uavtrack_tools.bag import iter_messages, mcap_statistics, read_custom_data, read_metadata
from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment

ROOT = Path(__file__).resolve().parents[2]
RUN_SYSTEM = ROOT / "scripts" / "run_system.py"
STEPS, UAVS = 100, 2
FIGURES = ("steps_completed", "position_rmse", "final_position_error", "nees_mean", "pcrlb_mean", "diverged",
           "missing_measurements", "late_measurements", "measurement_to_command_ms_p50",
           "measurement_to_command_ms_p99", "stale_uavs")


def run_system_args(env, out, *options) -> list[str]:
    return [sys.executable, str(RUN_SYSTEM), "--domain-id", env["ROS_DOMAIN_ID"], "--out", str(out), *map(str, options)]


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """One complete lockstep run of STEPS steps, shared by the read-only tests of this module
    (module-scoped, so it claims its domain id the way the ros_env fixture does)."""
    out = tmp_path_factory.mktemp("lockstep") / "run"
    with claim_domain_id() as claim:
        env = isolated_environment(claim.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        result = subprocess.run(run_system_args(env, out, "--steps", STEPS, "--quiet", "--no-plots"), env=env,
                                capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    return out


def loop_topic_counts(steps: int, uavs: int) -> dict[str, int]:
    """What the publishers send in lockstep: one message per step on every loop topic (steps 0..S
    for state, 1..S for measurements and commands). /diagnostics: the base's S+1 (counted apart: the UAVs
    add a status whenever a counter changes); /visualization at ``system.marker_rate`` (counted apart)."""
    counts = {topics.TARGET_TRUTH: steps + 1, topics.TARGET_ESTIMATE: steps + 1, topics.CLOCK: steps + 1}
    for i in range(uavs):
        counts[topics.uav_topic(i, topics.UAV_ODOM)] = steps + 1
        counts[topics.uav_topic(i, topics.UAV_MEASUREMENT)] = steps
        counts[topics.uav_topic(i, topics.UAV_CMD_HEADING)] = steps
    return counts


def metadata_counts(bag) -> dict[str, int]:
    return {t["topic_metadata"]["name"]: t["message_count"] for t in read_metadata(bag)["topics_with_message_count"]}


def stamp_step(message) -> int:
    stamp = message.clock if hasattr(message, "clock") else message.header.stamp
    return stamp.sec + round(stamp.nanosec * 1e-9)


def test_bag_decodes_and_equals_the_offline_simulation(lockstep_run):
    bag = lockstep_run / "bag"
    by_mcap = list(read_ros2_messages(str(next(bag.glob("*.mcap")))))
    by_rclpy = list(iter_messages(bag))
    total = read_metadata(bag)["message_count"]
    assert len(by_mcap) == len(by_rclpy) == total
    assert Counter(m.channel.topic for m in by_mcap) == Counter(m.topic for m in by_rclpy)
    assert set(loop_topic_counts(STEPS, UAVS)) | {topics.DIAGNOSTICS} <= {m.topic for m in by_rclpy}

    mcap_x = sorted(m.ros_msg.pose.pose.position.x for m in by_mcap if m.channel.topic == topics.TARGET_ESTIMATE)
    estimates, truths = {}, {}
    for m in by_rclpy:
        if m.topic == topics.TARGET_ESTIMATE:
            state, _blocks, k = conversions.estimate_from_message(m.message, 1.0)
            estimates[k] = state
        elif m.topic == topics.TARGET_TRUTH:
            state, k = conversions.truth_from_message(m.message, 1.0)
            truths[k] = state
    assert sorted(estimates) == sorted(truths) == list(range(STEPS + 1))
    assert mcap_x == sorted(state[0] for state in estimates.values())

    offline = simulate(load_scenario(lockstep_run / "params.yaml"))
    bag_estimate = np.array([estimates[k] for k in range(STEPS + 1)])
    bag_truth = np.array([truths[k] for k in range(STEPS + 1)])
    assert np.max(np.abs(bag_estimate[:, :2] - offline.estimate[:, :2])) <= 1e-6
    assert np.max(np.abs(bag_estimate - offline.estimate)) <= 1e-6
    assert np.max(np.abs(bag_truth - offline.truth)) <= 1e-6


def test_counts_equal_mcap_statistics_and_what_was_published(lockstep_run):
    bag = lockstep_run / "bag"
    counts = metadata_counts(bag)
    statistics = mcap_statistics(bag)
    with open(next(bag.glob("*.mcap")), "rb") as stream:
        from mcap.reader import make_reader
        channels = make_reader(stream).get_summary().channels
    assert {channels[c].topic: n for c, n in statistics.channel_message_counts.items() if n} == \
        {t: n for t, n in counts.items() if n}
    assert statistics.message_count == read_metadata(bag)["message_count"] == sum(counts.values())

    expected = loop_topic_counts(STEPS, UAVS)
    assert {t: counts[t] for t in expected} == expected
    publishers = Counter()
    base_steps = Counter()
    for m in iter_messages(bag, topics=[topics.DIAGNOSTICS]):
        names = {status.name.split(":")[0] for status in m.message.status}
        assert len(names) == 1, names  # one publisher per array
        publishers[names.pop()] += 1
        if any(status.name == diagnostics.FILTER_STATUS for status in m.message.status):
            base_steps[stamp_step(m.message)] += 1
    assert base_steps == Counter({k: 1 for k in range(STEPS + 1)})
    assert set(publishers) <= {"base_station", "uav1", "uav2"} and sum(publishers.values()) == counts[topics.DIAGNOSTICS]

    # what the publishers sent: every publisher's steps, each exactly once (no loss, no duplicate) ...
    steps: dict[str, Counter] = {t: Counter() for t in [*expected, topics.VISUALIZATION]}
    for m in iter_messages(bag, topics=list(steps)):
        if m.topic == topics.VISUALIZATION:
            for marker_ns in {marker.ns for marker in m.message.markers} & {"target", "estimate"}:
                steps[m.topic][(marker_ns, stamp_step(m.message.markers[0]))] += 1
        else:
            steps[m.topic][stamp_step(m.message)] += 1
    for topic, seen in steps.items():
        if topic == topics.VISUALIZATION:     # the sim's and the base's, the first and last step among them
            drawn = {ns: {k for n, k in seen if n == ns} for ns in ("target", "estimate")}
            assert all({0, STEPS} <= ks for ks in drawn.values()), drawn
            assert set(seen.values()) == {1} and sum(seen.values()) == counts[topics.VISUALIZATION], seen
            continue
        elif topic.endswith(topics.UAV_MEASUREMENT) or topic.endswith(topics.UAV_CMD_HEADING):
            want = Counter({k: 1 for k in range(1, STEPS + 1)})
        else:
            want = Counter({k: 1 for k in range(STEPS + 1)})
        assert seen == want, topic
    # ... and the nodes' own account of how many steps they published
    logs = {name: (lockstep_run / "logs" / f"{name}.log").read_text() for name in ("sim", "base_station", "uav1", "uav2")}
    assert f"sim finished after step {STEPS}" in logs["sim"]
    assert f"base station finished: {STEPS} steps, 0 missing, 0 late" in logs["base_station"]
    for i in (1, 2):
        assert f"UAV {i} finished: {STEPS} steps" in logs[f"uav{i}"]


def test_bag_holds_the_scenario_and_analyze_reproduces_the_summary(lockstep_run, tmp_path):
    bag = lockstep_run / "bag"
    custom = read_custom_data(bag)
    assert custom["uavtrack.scenario"] == (lockstep_run / "params.yaml").read_text()
    assert custom["uavtrack.controller"] == "osa" and custom["uavtrack.seed"] == "0"

    figures_file = tmp_path / "figures.json"
    result = run_uavtrack(["bag", "analyze", bag, "--out", tmp_path / "plots", "--json", figures_file], env=None,
                          timeout=120)
    assert result.returncode == 0, result.stderr
    summary = json.loads((lockstep_run / "summary.json").read_text())
    figures = json.loads(figures_file.read_text())
    assert summary["steps_completed"] == STEPS
    assert {k: figures[k] for k in FIGURES} == {k: summary[k] for k in FIGURES}
    assert figures["messages_read"][topics.TARGET_ESTIMATE] == STEPS + 1
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["osa_seed0_error.png", "osa_seed0_trajectory.png"]
    for row in ("controller / seed / UAVs       osa / 0 / 2", f"steps completed                {STEPS} of {STEPS}",
                f"position RMSE                  {summary['position_rmse']:.3f} m"):
        assert row in result.stdout, result.stdout

    wrong_dir = run_uavtrack(["bag", "analyze", lockstep_run], env=None)
    assert wrong_dir.returncode == 2 and f"the run's bag is '{bag}'" in wrong_dir.stderr


def test_sigint_mid_run_leaves_a_readable_bag(ros_env, processes, tmp_path):
    out = tmp_path / "interrupted"
    run = processes(run_system_args(ros_env, out, "--steps", 900, "--no-plots"), ros_env)
    run.wait_for(progress_at_least(180, 900), timeout=90)
    assert run.interrupt(signal.SIGINT, timeout=60) == 130, run.output

    bag = out / "bag"
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and "interrupted by SIGINT" in summary["reason"]
    statistics = mcap_statistics(bag)  # finished MCAP: summary and footer are there
    assert statistics is not None and statistics.message_count == read_metadata(bag)["message_count"]
    counts = metadata_counts(bag)
    assert {channel: n for channel, n in counts.items() if n} == \
        dict(Counter(m.topic for m in iter_messages(bag)))
    decoded = list(read_ros2_messages(str(next(bag.glob("*.mcap")))))
    assert len(decoded) == statistics.message_count

    estimates = {}
    for m in iter_messages(bag, topics=[topics.TARGET_ESTIMATE]):
        state, _blocks, k = conversions.estimate_from_message(m.message, 1.0)
        estimates[k] = state
    recorded = sorted(estimates)
    assert recorded == list(range(len(recorded))) and summary["steps_completed"] <= recorded[-1] < 900
    offline = simulate(load_scenario(out / "params.yaml"), steps=recorded[-1])
    assert np.max(np.abs(np.array([estimates[k] for k in recorded]) - offline.estimate)) <= 1e-6

    analysis = run_uavtrack(["bag", "analyze", bag, "--no-plots"], env=None, timeout=120)
    assert analysis.returncode == 0, analysis.stderr
    assert re.search(rf"steps completed\s+{recorded[-1]} of 900", analysis.stdout), analysis.stdout


def test_introspection_of_a_live_run(ros_env, processes, tmp_path):
    run = processes(run_system_args(ros_env, tmp_path / "live", "--mode", "realtime", "--rate", 20, "--steps", 600,
                                    "--no-plots", "--no-record"), ros_env)
    run.wait_for(progress_at_least(0, 600), timeout=90)

    echo = run_uavtrack(["topic", "echo", topics.TARGET_ESTIMATE, "--once", "--timeout", "60"], ros_env)
    assert echo.returncode == 0, echo.stderr
    for fragment in ("header:\n  stamp:\n    sec: ", "  frame_id: map\n", "child_frame_id: target\n",
                     "pose:\n  pose:\n    position:\n      x: ", "    orientation:\n", "  covariance:\n  - ",
                     "twist:\n  twist:\n    linear:\n      x: ", "    angular:\n"):
        assert fragment in echo.stdout, echo.stdout
    assert echo.stdout.count("\n  - ") == 72 and echo.stdout.rstrip().endswith("---")

    want = ["/base_station", "/run_system", "/sim", "/uav1/uav", "/uav2/uav"]
    nodes = run_uavtrack_until(["node", "list"], ros_env, lambda r: sorted(r.stdout.split()) == want)
    assert nodes.returncode == 0 and sorted(nodes.stdout.split()) == want, nodes

    info = run_uavtrack_until(["topic", "info", topics.TARGET_ESTIMATE, "-v"], ros_env,
                              lambda r: "Node name: base_station" in r.stdout and "Publisher count: 1" in r.stdout)
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert "Type: nav_msgs/msg/Odometry" in lines and "Publisher count: 1" in lines
    publisher = info.stdout[info.stdout.index("Node name: base_station"):].split("\n\n")[0].splitlines()
    for line in ("Endpoint type: PUBLISHER", "QoS profile:", "  Reliability: RELIABLE",
                 "  Durability: TRANSIENT_LOCAL", "  Lifespan: Infinite", "  Deadline: Infinite",
                 "  Liveliness: AUTOMATIC"):
        assert line in publisher, info.stdout
    assert run.interrupt(signal.SIGINT, timeout=60) == 130, run.output


def test_node_list_shows_every_uav_node_of_a_fleet_run(ros_env, processes, tmp_path):
    """UAV nodes hosted in fleet processes are nodes of their own, as listed by ``uavtrack node list``."""
    run = processes(run_system_args(ros_env, tmp_path / "fleet", "--uavs", 4, "--uav-processes", 2, "--mode",
                                    "realtime", "--rate", 20, "--steps", 600, "--no-plots", "--no-record"), ros_env)
    run.wait_for(progress_at_least(0, 600), timeout=90)
    want = ["/base_station", "/fleet1", "/fleet2", "/run_system", "/sim"] + [f"/uav{i}/uav" for i in range(1, 5)]
    nodes = run_uavtrack_until(["node", "list"], ros_env, lambda r: sorted(r.stdout.split()) == want)
    assert nodes.returncode == 0 and sorted(nodes.stdout.split()) == want, nodes
    assert run.interrupt(signal.SIGINT, timeout=60) == 130, run.output
