"""Issue 11: the graph over a real network, every process on a host of its own (network namespaces on
one bridge, scripts/run_multihost.py), with lossy and broken links (iptables inside a host).

Each test runs the harness as a subprocess on its own domain id; the harness deletes its network
whatever happens, which every test checks."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uavtrack_core.scenario import load_scenario
from uavtrack_tools.net import ddsnet, linkfaults, netns
from uavtrack_tools.ros.domains import PROFILE_VARIABLES

from .helpers import FIRST_PROGRESS, ROOT, bag_estimates, offline_estimates, pid_alive, summary, wait_for_line

RUN_MULTIHOST = ROOT / "scripts" / "run_multihost.py"
UAVTRACK = [sys.executable, "-m", "uavtrack_tools.cli"]

pytestmark = pytest.mark.skipif(netns.unavailable_reason() is not None,
                                reason=f"virtual network unavailable: {netns.unavailable_reason()}")
needs_iptables = pytest.mark.skipif(linkfaults.unavailable_reason() is not None,
                                    reason=f"link faults unavailable: {linkfaults.unavailable_reason()}")


def argv(env, out, *args, quiet=True):
    return [sys.executable, str(RUN_MULTIHOST), "--domain-id", env["ROS_DOMAIN_ID"], "--out", str(out),
            *(["--quiet"] if quiet else []), "--no-plots", *args]


def run_multihost(env, out: Path, *args, timeout=240.0) -> subprocess.CompletedProcess:
    proc = subprocess.Popen(argv(env, out, *args), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)      # let the harness delete its network
            proc.communicate(timeout=30)
    assert_network_gone(proc.pid)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def assert_network_gone(harness_pid: int) -> None:
    left = [n for n in netns.namespaces() if n.startswith(f"uavtrack-{harness_pid}-")]
    assert left == [], f"namespaces left behind: {left}"


def assert_equals_offline_exactly(out: Path, steps: int) -> None:
    est = bag_estimates(out)
    assert sorted(est) == list(range(steps + 1))
    ros = np.array([est[k] for k in range(steps + 1)])
    assert np.array_equal(ros, offline_estimates(out))


def assert_every_process_on_its_own_host(s: dict) -> None:
    hosts = s["network"]["hosts"]
    assert set(hosts) == {"orchestrator", *s["nodes"]}
    assert len({h["address"] for h in hosts.values()}) == len(hosts)


@pytest.mark.parametrize("extra", [("--discovery", "multicast"), ("--discovery", "static-peers", "--firewall")],
                         ids=["multicast", "static-peers-firewalled"])
def test_lockstep_across_hosts_equals_offline(ros_env, tmp_path, extra):
    if "--firewall" in extra and linkfaults.unavailable_reason():
        pytest.skip(f"the firewall needs iptables: {linkfaults.unavailable_reason()}")
    out = tmp_path / "run"
    result = run_multihost(ros_env, out, "--steps", "60", "--seed", "4", *extra)
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 60
    assert_every_process_on_its_own_host(s)
    assert s["network"]["multicast"] is (extra[1] == "multicast")   # static peers: the bridge carries none
    assert_equals_offline_exactly(out, 60)


def host_pids(out: Path) -> dict[str, int]:
    """node name -> pid of the run's live node processes (their argv names the run's params file)."""
    from .helpers import find_child
    found = {}
    for name, item in (("sim", "uavtrack_sim.node"), ("base_station", "uavtrack_base.node"),
                       ("uav1", "__ns:=/uav1"), ("uav2", "__ns:=/uav2")):
        pid = find_child(out, item)
        if pid is not None:
            found[name] = pid
    return found


def test_realtime_across_hosts_counts_late_and_missing_and_shares_nothing_but_the_network(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(argv(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "100", quiet=False),
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(proc, FIRST_PROGRESS, timeout=120)
        pids = host_pids(out)
        assert set(pids) == {"sim", "base_station", "uav1", "uav2"}
        namespaces = {os.readlink(f"/proc/{pid}/ns/net") for pid in pids.values()}
        assert len(namespaces) == 4 and os.readlink("/proc/self/ns/net") not in namespaces
        for name, pid in pids.items():      # no Fast DDS shared memory: the hosts talk over UDP only
            maps = Path(f"/proc/{pid}/maps").read_text()
            assert "/dev/shm/fastrtps_" not in maps, name
        network = json.loads((out / "network.json").read_text())
        uav1 = network["hosts"]["uav1"]["netns"]
        # the host's sockets are on the ports the deployment guide computes
        udp = subprocess.run(["ip", "netns", "exec", uav1, "cat", "/proc/net/udp"], capture_output=True, text=True,
                             check=True).stdout.splitlines()[1:]
        bound = {int(line.split()[1].split(":")[1], 16) for line in udp}
        ports = ddsnet.dds_ports(int(ros_env["ROS_DOMAIN_ID"]))
        assert {ports["discovery_multicast"], ports["discovery_unicast"][0], ports["user_unicast"][0]} <= bound
        # `uavtrack node list` from a UAV host sees every node on the other hosts
        # (with the variables the deployment guide gives every host)
        host_env = dict(ros_env, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                        **{name: str(out / "fastdds_profile.xml") for name in PROFILE_VARIABLES})
        listing = subprocess.run(["ip", "netns", "exec", uav1, *UAVTRACK, "node", "list", "--domain-id",
                                  ros_env["ROS_DOMAIN_ID"]], env=host_env, capture_output=True, text=True, timeout=60)
        assert {"/sim", "/base_station", "/uav1/uav", "/uav2/uav", "/run_system"} <= set(listing.stdout.split()), \
            listing.stdout + listing.stderr
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=30)
    assert proc.returncode == 0
    assert_network_gone(proc.pid)
    s = summary(out)
    assert s["complete"] and s["mode"] == "realtime" and s["steps_completed"] == 100
    assert isinstance(s["missing_measurements"], int) and isinstance(s["late_measurements"], int)
    assert s["final_position_error"] < 100.0


@needs_iptables
def test_lockstep_through_a_lossy_link_completes_every_step_and_equals_offline(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_multihost(ros_env, out, "--steps", "80", "--seed", "2", "--drop", "uav1:0.05")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 80
    drops = s["network"]["drops"]["uav1"]
    assert drops["probability"] == 0.05 and drops["dropped"] > 0 and drops["received"] > drops["dropped"]
    assert_equals_offline_exactly(out, 80)     # reliable QoS retransmitted every lost sample


@needs_iptables
def test_realtime_through_a_lossy_link_counts_late_and_missing_and_stays_bounded(ros_env, tmp_path):
    out = tmp_path / "run"
    result = run_multihost(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", "80",
                           "--drop", "uav1:0.05")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == 80
    assert s["network"]["drops"]["uav1"]["dropped"] > 0
    assert isinstance(s["missing_measurements"], int) and isinstance(s["late_measurements"], int)
    assert "missing / late" in result.stdout
    assert math.isfinite(s["position_rmse"]) and s["final_position_error"] < 100.0


@needs_iptables
def test_a_cut_off_uav_host_goes_stale_flies_its_failsafe_and_rejoins(ros_env, tmp_path):
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag

    out = tmp_path / "run"
    steps, cut_at, cut_for = 90, 30, 20
    result = run_multihost(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", str(steps),
                           "--cut", f"uav1@{cut_at}+{cut_for}")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == steps
    (cut,) = s["network"]["cuts"]
    (down, up) = cut["events"]
    assert (down["event"], up["event"]) == ("cut", "restored")
    assert cut_at <= down["after_step"] and cut_at + cut_for <= up["after_step"]
    stale = [f for f in s["faults"] if f["kind"] == "uav_stale" and f["node"] == "uav1"]
    rejoined = [f for f in s["faults"] if f["kind"] == "uav_rejoined" and f["node"] == "uav1"]
    # stale while it is cut off (how many steps after the cut depends on the machine's load: a realtime
    # step is 0.1 s here, and one hog on a core put it 6 steps after)
    assert len(stale) == 1 and down["after_step"] <= stale[0]["step"] < up["after_step"]
    assert len(rejoined) == 1 and up["after_step"] <= rejoined[0]["step"] < steps
    assert s["uav_last_used_step"]["uav1"] == steps     # its measurements are used again to the end
    log = (out / "logs" / "uav1.log").read_text()
    assert "command-loss failsafe engaged" in log and "failsafe released" in log
    engaged = int(log.split("command-loss failsafe engaged")[0].rsplit("step ", 1)[1].split(":")[0])
    released = int(log.split("failsafe released")[0].rsplit("step ", 1)[1].split(":")[0])
    assert down["after_step"] < engaged < released
    # the orbit, from the odometry the UAV sent during the cut (retransmitted once the link was back)
    headings = {}
    for m in read_bag(out / "bag", topics=["/uav1/odom"]):
        _pos, heading, k = conversions.uav_state_from_message(m.message, 1.0)
        headings[k] = heading
    assert sorted(headings) == list(range(steps + 1))
    turn_limit = load_scenario().turn_limit
    for k in range(engaged, released):
        turn = (headings[k] - headings[k - 1] + math.pi) % (2 * math.pi) - math.pi
        assert turn == pytest.approx(turn_limit, abs=1e-9), k
    assert s["final_position_error"] < 100.0


@needs_iptables
def test_a_team_member_cut_off_its_peers_gets_every_record_back(ros_env, tmp_path):
    """A decentralized team of 3 across hosts, UAV 2's host cut off for 20 steps: its peers and it time out
    on each other and track apart; once the link is back the catch-up resends the records each side
    missed, and every UAV has fused every record of the run."""
    from uavtrack_tools.run.analyze import analyze_bag

    config = tmp_path / "team.yaml"
    # a history long enough for the whole outage: then the records each side missed are all resent in time
    config.write_text("/**:\n  ros__parameters:\n    system:\n      step_timeout: 1.0\n"
                      "    team:\n      history_steps: 40\n")
    out = tmp_path / "run"
    steps = 70
    result = run_multihost(ros_env, out, "--architecture", "decentralized", "--uavs", "3", "--steps", str(steps),
                           "--config", str(config), "--cut", "uav2@15+20")
    assert result.returncode == 0, result.stdout + result.stderr
    s = summary(out)
    assert s["complete"] and s["steps_completed"] == steps and sorted(s["nodes"]) == ["sim", "uav1", "uav2", "uav3"]
    (cut,) = s["network"]["cuts"]
    down, up = cut["events"]
    assert (down["event"], up["event"]) == ("cut", "restored")
    collector = analyze_bag(out / "bag").collector
    spread = [float(np.abs(collector.estimates[k] - collector.estimates[k, :1]).max()) for k in range(steps + 1)]
    assert max(spread[down["after_step"]:]) > 0.1, (spread, s["per_uav_timeouts"])  # apart once cut off
    # once the link is back the catch-up delivers every record to every UAV: each has fused all of them
    # (before the catch-up fused what came from a peer it had not waited for, one ended 2-3 short)
    assert s["per_uav_fused"] == [3 * steps] * 3, (s["per_uav_fused"], spread[20:])
    assert sum(s["per_uav_fused_late"]) > 0 and s["per_uav_stale"] == [0, 0, 0]


def test_sigint_stops_the_run_and_deletes_the_network(ros_env, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(argv(ros_env, out, "--mode", "realtime", "--rate", "5", "--steps", "500", quiet=False),
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_line(proc, FIRST_PROGRESS, timeout=120)
        assert any(n.startswith(f"uavtrack-{proc.pid}-") for n in netns.namespaces())
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130
    assert_network_gone(proc.pid)
    s = summary(out)
    assert s["complete"] is False and "SIGINT" in s["reason"]
    for name, node in s["nodes"].items():
        assert not pid_alive(node["pid"]), name


def test_a_failed_run_and_bad_input_leave_no_network(ros_env, tmp_path):
    # the base kills itself before it closes step 6 (--kill), and in realtime the sim goes on without it
    result = run_multihost(ros_env, tmp_path / "a", "--mode", "realtime", "--rate", "10", "--steps", "40",
                           "--kill", "base_station@5")
    assert result.returncode == 1 and "base_station" in result.stderr
    result = run_multihost(ros_env, tmp_path / "b", "--steps", "40", "--drop", "uav7:0.05")
    assert result.returncode == 2 and "unknown host 'uav7'" in result.stderr
    assert not (tmp_path / "b").exists()
