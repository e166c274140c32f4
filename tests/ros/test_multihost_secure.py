"""The secure transport across hosts (scripts/run_multihost.py --secure): every process on a host of its
own, TLS over TCP only, each listening on its host's address; rogue hosts on the same bridge get nothing
in or out; faults over TLS (loss, a cut, the port firewall); bad input refused before anything starts;
and the deployment guide's by-hand secure steps rehearsed across the namespaces.

One test per run (the runs are the cost: each test's assertions share its run)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from uavtrack_msgs_py import topics
from uavtrack_tools.net import linkfaults, netns
from uavtrack_tools.secure import keystore as ks

from .helpers import summary
from .test_multihost import (
    UAVTRACK,
    assert_equals_offline_exactly,
    assert_every_process_on_its_own_host,
    run_multihost,
)

pytestmark = [pytest.mark.skipif(netns.unavailable_reason() is not None,
                                 reason=f"virtual network unavailable: {netns.unavailable_reason()}"),
              pytest.mark.skipif(linkfaults.unavailable_reason() is not None,
                                 reason=f"link faults unavailable: {linkfaults.unavailable_reason()}")]

ATTACKERS = ("stock_multicast", "stock_unicast", "plain_tcp", "tls_no_certificate", "tls_other_ca")


def secure_run(ros_env, out, *args, timeout=240.0):
    result = run_multihost(ros_env, out, "--secure", "--startup-timeout", "60", *args, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr
    return summary(out)


def assert_tls_at_each_host(s: dict) -> None:
    transport, hosts = s["transport"], s["network"]["hosts"]
    assert transport["transport"] == "TCPv4+TLS"
    assert transport["addresses"] == {name: hosts["orchestrator" if name == "run_system" else name]["address"]
                                      for name in transport["addresses"]}


def assert_rogues_got_nothing(s: dict, kinds) -> None:
    counts = s["network"]["rogues"]
    assert set(counts) == set(kinds)
    for kind, c in counts.items():
        assert c["published"] > 0, (kind, c)           # it tried, all through the run
        assert c["received"] == {} and c["matched"] == 0, (kind, c)


def assert_commands_only_from_the_base(out: Path, s: dict, steps: int) -> None:
    from uavtrack_tools.bag import iter_messages
    bag = Counter(m.topic for m in iter_messages(out / "bag"))
    assert bag[topics.uav_topic(0, topics.UAV_CMD_HEADING)] == bag[topics.uav_topic(1, topics.UAV_CMD_HEADING)]
    for kind in ("command_refused", "command_duplicate"):
        assert kind not in s["fault_counts"], s["fault_counts"]


def test_rogue_hosts_get_nothing_in_or_out_of_a_secure_run_across_hosts(ros_env, tmp_path):
    """Five rogue hosts on the bridge, started before the run and kept through it (the stock transports
    with multicast and with unicast discovery, plain TCP to the listening ports, TLS with no certificate,
    TLS with another CA's): none receives a message or matches a subscription; every process of the run
    is on its own host with TLS at its host's address; lockstep equals the offline simulation exactly (the
    run without rogues)."""
    out = tmp_path / "run"
    s = secure_run(ros_env, out, "--steps", "60", "--seed", "4", *(f"--rogue={k}" for k in ATTACKERS))
    assert s["complete"] and s["steps_completed"] == 60
    assert_every_process_on_its_own_host(s)
    assert_tls_at_each_host(s)
    assert_rogues_got_nothing(s, ATTACKERS)
    assert {c["address"] for c in s["network"]["rogues"].values()}.isdisjoint(
        h["address"] for h in s["network"]["hosts"].values())
    assert_commands_only_from_the_base(out, s, 60)
    assert_equals_offline_exactly(out, 60)


def test_a_firewalled_lossy_secure_run_completes_and_shuts_out_a_certificate_of_its_own_ca(ros_env, tmp_path):
    """--firewall with --secure opens only each listener's TCP port, to the plan's addresses of its peers;
    with 5% of uav1's packets dropped too, lockstep completes every step and equals offline (TCP
    retransmits), on a bridge that carries no multicast. A rogue host with a certificate of the run's own CA under a name the plan does not
    place (TLS checks only the CA: without the firewall it is a member) gets nothing in or out."""
    out = tmp_path / "run"
    s = secure_run(ros_env, out, "--steps", "60", "--seed", "2", "--firewall", "--drop", "uav1:0.05",
                   "--discovery", "static-peers", "--rogue", "tls_unlisted")
    assert s["complete"] and s["steps_completed"] == 60 and s["network"]["multicast"] is False
    drops = s["network"]["drops"]["uav1"]
    assert drops["dropped"] > 0 and drops["received"] > drops["dropped"]
    ports, addresses = s["transport"]["ports"], s["transport"]["addresses"]
    opened = s["network"]["firewall"]
    for host, rules in opened.items():
        name = "run_system" if host == "orchestrator" else host
        assert {r["tcp_port"] for r in rules} == ({ports[name]} if name in ports else set()), (host, rules)
        assert {r["from"] for r in rules} <= set(addresses.values()), (host, rules)
    # the base is reached by every UAV host; the UAV hosts accept no connection at all
    assert {r["from"] for r in opened["base_station"]} >= {addresses["uav1"], addresses["uav2"]}
    assert opened["uav1"] == opened["uav2"] == []
    assert_rogues_got_nothing(s, ["tls_unlisted"])
    assert_equals_offline_exactly(out, 60)


def test_a_cut_off_secure_uav_host_goes_stale_and_rejoins_over_tls(ros_env, tmp_path):
    """Realtime over TLS across hosts, uav1's host cut off for 20 steps: stale while cut, its failsafe
    engaged, and rejoined once the link is back (its measurements used to the last step)."""
    out = tmp_path / "run"
    steps, cut_at, cut_for = 90, 30, 20
    s = secure_run(ros_env, out, "--mode", "realtime", "--rate", "10", "--steps", str(steps), "--no-record",
                   "--cut", f"uav1@{cut_at}+{cut_for}")
    assert s["complete"] and s["steps_completed"] == steps and s["mode"] == "realtime"
    assert_tls_at_each_host(s)
    (cut,) = s["network"]["cuts"]
    down, up = cut["events"]
    stale = [f for f in s["faults"] if f["kind"] == "uav_stale" and f["node"] == "uav1"]
    rejoined = [f for f in s["faults"] if f["kind"] == "uav_rejoined" and f["node"] == "uav1"]
    assert len(stale) == 1 and down["after_step"] <= stale[0]["step"] < up["after_step"], s["faults"]
    assert len(rejoined) == 1 and up["after_step"] <= rejoined[0]["step"] < steps, s["faults"]
    assert s["uav_last_used_step"]["uav1"] == steps
    assert "dead_link" not in s["fault_counts"]            # an outage is not a dead link
    log = (out / "logs" / "uav1.log").read_text()
    assert "command-loss failsafe engaged" in log and "failsafe released" in log
    assert s["final_position_error"] < 100.0


def test_bad_secure_input_is_refused_before_anything_starts(ros_env, tmp_path):
    """A keystore missing a host's certificate, one whose address plan is not the hosts', a TCP rogue
    without --secure: exit 2 naming the host and the file, no run directory, no namespace."""
    store = ks.create_keystore(tmp_path / "ks", ["run_system", "sim", "uav1", "base_station"])
    elsewhere = ks.create_keystore(tmp_path / "ks2", ["run_system", "sim", "uav1", "uav2", "base_station"],
                                   addresses={"uav1": "10.0.0.3"})
    cases = [(("--keystore", str(store)), ["host uav2 (10.77.0.4)", str(ks.cert_path(store, "uav2")), "missing"]),
             (("--keystore", str(elsewhere)), ["host uav1 is at 10.77.0.3", str(ks.cert_path(elsewhere, "uav1")),
                                               "names 10.0.0.3"]),
             (("--rogue", "plain_tcp"), ["need --secure"])]
    for k, (args, expected) in enumerate(cases):
        out = tmp_path / f"run{k}"
        result = run_multihost(ros_env, out, "--steps", "5", *args, timeout=60)
        assert result.returncode == 2, result.stderr
        for text in expected:
            assert text in result.stderr, (text, result.stderr)
        assert not out.exists()


def wait_for_text(path: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not (path.exists() and text in path.read_text(errors="replace")):
        assert proc.poll() is None and time.monotonic() < deadline, \
            f"no {text!r} in {path}: {path.read_text(errors='replace') if path.exists() else ''}"
        time.sleep(0.05)


def test_the_guides_secure_steps_by_hand_across_hosts(ros_env, tmp_path):
    """docs/secure.md's by-hand steps on the harness's namespaces: `uavtrack keystore create` with each
    host's address, each node started in its host with its env file (the UAV hosts first, then the base,
    then the sim; autostart), `uavtrack node list` from two hosts with the tool's env file lists every
    node, and the run completes. Started with another host's env file, a node refuses, saying so."""
    from uavtrack_core.scenario import load_scenario, write_params_file

    domain = ros_env["ROS_DOMAIN_ID"]
    params = tmp_path / "params.yaml"
    write_params_file(load_scenario(None, steps=40, **{"system.mode": "realtime", "system.rate": 4.0}), params)
    ros = ["--ros-args", "--params-file", str(params), "-p", "autostart:=true"]
    commands = {"uav1": ["uavtrack_uav.node", *ros, "-r", "__ns:=/uav1", "-p", "use_sim_time:=true"],
                "uav2": ["uavtrack_uav.node", *ros, "-r", "__ns:=/uav2", "-p", "use_sim_time:=true"],
                "base_station": ["uavtrack_base.node", *ros, "-p", "use_sim_time:=true"],
                "sim": ["uavtrack_sim.node", *ros]}
    env = {k: v for k, v in ros_env.items() if "PROFILES_FILE" not in k}
    procs: dict[str, subprocess.Popen] = {}

    def on_host(host, env_file, argv, log):
        shell = f". {env_file} && exec {' '.join(argv)}"
        return subprocess.Popen([*net.hosts[host].exec_prefix(), "bash", "-c", shell], env=env,
                                stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True)

    with netns.VirtualNetwork() as net:
        for name in commands:
            net.add_host(name)
        d = tmp_path / "ks"
        created = subprocess.run([*UAVTRACK, "keystore", "create", str(d), "--domain-id", domain, "--uavs", "2",
                                  *(f"--address={n}={h.address}" for n, h in net.hosts.items())],
                                 env=env, capture_output=True, text=True, timeout=60)
        assert created.returncode == 0, created.stderr
        wrong = on_host("uav1", d / "env" / "uav2.env", [sys.executable, "-m", *commands["uav2"]], tmp_path / "wrong.log")
        assert wrong.wait(timeout=60) == 2
        refusal = (tmp_path / "wrong.log").read_text()
        assert "certificate of uav2" in refusal and "another host's certificate" in refusal, refusal
        try:
            for name, argv in commands.items():     # the order the guide gives: UAVs, base, sim
                procs[name] = on_host(name, d / "env" / f"{name}.env", [sys.executable, "-m", *argv],
                                      tmp_path / f"{name}.log")
                wait_for_text(tmp_path / f"{name}.log", "[INFO] [", procs[name], 60)
            wait_for_text(tmp_path / "sim.log", "realtime: a step every", procs["sim"], 60)
            listings = {host: on_host(host, d / "env" / "tool.env", [*UAVTRACK, "node", "list", "--spin-time", "6"],
                                      tmp_path / f"list_{host}.log") for host in ("uav2", "base_station")}
            for host, listing in listings.items():
                assert listing.wait(timeout=60) == 0
                listed = set((tmp_path / f"list_{host}.log").read_text().split())
                assert {"/sim", "/base_station", "/uav1/uav", "/uav2/uav"} <= listed, (host, listed)
            for name, proc in procs.items():
                assert proc.wait(timeout=60) == 0, (name, (tmp_path / f"{name}.log").read_text()[-2000:])
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    assert "sim finished after step 40" in (tmp_path / "sim.log").read_text()
