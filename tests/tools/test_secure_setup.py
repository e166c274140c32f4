"""The secure transport's set-up without ROS: the keystore and its checks, the profiles'
port plan, run_system's refusal of a bad keystore, the TCP-only check."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import xml.etree.ElementTree as ET
from itertools import combinations
from pathlib import Path

import pytest

from uavtrack_tools.ros.layout import process_names
from uavtrack_tools.secure import keystore as ks
from uavtrack_tools.secure.plan import plan_secure_graph
from uavtrack_tools.secure.verify import not_tcp_only

ROOT = Path(__file__).resolve().parents[2]
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
NAMES = ["run_system", "sim", "uav1", "uav2", "base_station"]


@pytest.fixture
def store(tmp_path):
    return ks.create_keystore(tmp_path / "ks", NAMES)


def test_a_new_keystore_passes_its_checks_with_owner_only_keys(store):
    assert ks.check_keystore(store, NAMES) == store
    for name in NAMES:
        assert stat.S_IMODE(ks.key_path(store, name).stat().st_mode) == 0o600
    assert not list(store.glob("ca.key")) and not list(store.glob("*ca*.key"))   # the CA's key is never written
    with pytest.raises(ks.KeystoreError, match="not overwriting"):
        ks.create_keystore(store, ["sim"])


def test_bad_keystores_are_refused_naming_the_file(store, tmp_path):
    other = ks.create_keystore(tmp_path / "other", ["sim"])
    cases = []
    bad = shutil.copytree(store, tmp_path / "missing")
    ks.key_path(bad, "uav1").unlink()
    cases.append((bad, r"private key of uav1 .*uav1\.key is missing"))
    bad = shutil.copytree(store, tmp_path / "mode")
    os.chmod(ks.key_path(bad, "sim"), 0o644)
    cases.append((bad, r"private key of sim .*sim\.key has mode 0644: .*owner only"))
    bad = shutil.copytree(store, tmp_path / "garbled")
    ks.key_path(bad, "base_station").write_text("not a key\n")
    cases.append((bad, r"private key of base_station .* cannot be loaded"))
    bad = shutil.copytree(store, tmp_path / "foreign")
    shutil.copy(ks.key_path(other, "sim"), ks.key_path(bad, "sim"))
    shutil.copy(ks.cert_path(other, "sim"), ks.cert_path(bad, "sim"))
    cases.append((bad, r"certificate of sim .*sim\.pem is not signed by the CA"))
    bad = shutil.copytree(store, tmp_path / "swapped")
    shutil.copy(ks.key_path(store, "uav2"), ks.key_path(bad, "uav1"))
    cases.append((bad, r"private key of uav1 .* does not belong to its certificate"))
    bad = shutil.copytree(store, tmp_path / "noca")
    (bad / "ca.pem").unlink()
    cases.append((bad, r"CA certificate .*ca\.pem is missing"))
    for directory, pattern in cases:
        with pytest.raises(ks.KeystoreError, match=pattern):
            ks.check_keystore(directory, NAMES)


def test_each_pair_of_processes_is_connected_from_exactly_one_side(tmp_path):
    names = ["run_system", *process_names(3), "tool"]
    plan = plan_secure_graph(tmp_path, 7, names, check_ports=False).write()
    ports = {e.name: e.port for e in plan.endpoints}
    listeners = ["run_system", "sim", "base_station", "tool"]
    assert [n for n in names if ports[n] is not None] == listeners   # the UAV processes only connect
    assert len({ports[n] for n in listeners}) == len(listeners)
    peers = {}
    for name in names:
        root = ET.parse(plan.profile_path(name)).getroot()
        assert root.find(".//f:useBuiltinTransports", NS).text == "false"
        descriptor = root.find(".//f:transport_descriptor", NS)
        assert descriptor.find("f:type", NS).text == "TCPv4" and descriptor.find("f:tls", NS) is not None
        listening = [int(p.text) for p in descriptor.findall("f:listening_ports/f:port", NS)]
        assert listening == ([ports[name]] if ports[name] is not None else [])
        peers[name] = {int(p.text) for p in root.findall(".//f:initialPeersList//f:physical_port", NS)}
    for a, b in combinations(names, 2):
        sides = (ports[b] is not None and ports[b] in peers[a]) + (ports[a] is not None and ports[a] in peers[b])
        # every pair with a listener is connected from exactly one side; two UAV processes never talk
        assert sides == (0 if ports[a] is None and ports[b] is None else 1), (a, b)
    assert "VerifyMode = Require" in (plan.directory / "openssl.cnf").read_text()


@pytest.mark.parametrize("n_uavs, uav_processes", [(2, None), (6, 2)])
def test_every_process_starts_before_the_listeners_it_connects_to(tmp_path, n_uavs, uav_processes):
    """start_stages: each process's first TCP attempt at each of its peers is refused (the peer is not up
    yet), the condition that avoids Fast DDS's dead-link race (see the function)."""
    names = ["run_system", *process_names(n_uavs, uav_processes)]
    plan = plan_secure_graph(tmp_path, 7, names, check_ports=False).write()
    stages = plan.start_stages()
    stage_of = {name: k for k, stage in enumerate(stages) for name in stage}
    stage_of["run_system"] = len(stages)                 # run_system's own participant comes last
    assert sorted(stage_of) == sorted(names)
    by_port = {e.port: e.name for e in plan.endpoints if e.port is not None}
    for name in names:
        root = ET.parse(plan.profile_path(name)).getroot()
        for port in (int(p.text) for p in root.findall(".//f:initialPeersList//f:physical_port", NS)):
            assert stage_of[by_port[port]] > stage_of[name], (name, by_port[port], stages)
    assert stages[0] == [n for n in names if n.startswith(("uav", "fleet"))]   # the connectors, together


def run_system(*args, tmp_path):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "run_system.py"), "--quiet", "--steps", "5",
                           "--out", str(tmp_path / "run"), *args], capture_output=True, text=True, timeout=60)


def test_run_system_refuses_a_bad_keystore_before_starting_anything(store, tmp_path):
    os.chmod(ks.key_path(store, "uav2"), 0o640)
    result = run_system("--keystore", str(store), tmp_path=tmp_path)
    assert result.returncode == 2
    assert f"--keystore: private key of uav2 {ks.key_path(store, 'uav2')} has mode 0640" in result.stderr
    assert not (tmp_path / "run").exists()
    fleet = run_system("--keystore", str(store), "--uavs", "2", "--uav-processes", "1", tmp_path=tmp_path)
    assert fleet.returncode == 2 and "certificate of fleet1" in fleet.stderr and "is missing" in fleet.stderr
    local = run_system("--secure", "--discovery-range", "LOCALHOST", tmp_path=tmp_path)
    assert local.returncode == 2 and "LOCALHOST" in local.stderr and not (tmp_path / "run").exists()


def test_uavtrack_keystore_create_writes_what_a_host_needs(tmp_path):
    result = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "keystore", "create", str(tmp_path / "d"),
                             "--uavs", "3", "--uav-processes", "1", "--domain-id", "9",
                             "--address", "base_station=10.0.0.5"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    d = tmp_path / "d"
    names = ["run_system", "sim", "fleet1", "base_station", "tool"]
    ks.check_keystore(d / "keystore", names)
    env = (d / "env" / "sim.env").read_text()
    assert "export ROS_DOMAIN_ID=9\n" in env and "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET" in env
    assert f"FASTRTPS_DEFAULT_PROFILES_FILE={(d / 'transport' / 'sim.xml').resolve()}" in env
    assert "<address>10.0.0.5</address>" in (d / "transport" / "fleet1.xml").read_text()
    assert "<listening_ports>" not in (d / "transport" / "fleet1.xml").read_text()
    # a pinned process's certificate names its address; the tool, not pinned, is looked for at every host
    from uavtrack_tools.net.secure_hosts import certificate_addresses
    assert certificate_addresses(ks.cert_path(d / "keystore", "base_station")) == ["10.0.0.5"]
    assert certificate_addresses(ks.cert_path(d / "keystore", "sim")) == []
    fleet_peers = (d / "transport" / "fleet1.xml").read_text()
    tool_port = next(line.split(":")[-1].split()[0] for line in result.stdout.splitlines() if " tool " in line)
    for address in ("10.0.0.5", "127.0.0.1"):
        assert f"<address>{address}</address><physical_port>{tool_port}</physical_port>" in fleet_peers
    for bad, message in (("uav9=10.0.0.9", "no such process"), ("uav1=ten", "not an IPv4 address")):
        refused = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "keystore", "create", str(tmp_path / "e"),
                                  "--address", bad], capture_output=True, text=True, timeout=60)
        assert refused.returncode == 2 and message in refused.stderr and not (tmp_path / "e").exists()
    again = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "keystore", "create", str(d)],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "not empty" in again.stderr


def test_the_tcp_only_check_finds_a_udp_socket(tmp_path):
    code = ("import socket, sys, time; s = socket.socket(socket.AF_INET, socket.SOCK_{}); s.bind(('127.0.0.1', 0)); "
            "print('ready', flush=True); time.sleep(60)")
    udp = subprocess.Popen([sys.executable, "-c", code.format("DGRAM")], stdout=subprocess.PIPE, text=True)
    tcp = subprocess.Popen([sys.executable, "-c", code.format("STREAM")], stdout=subprocess.PIPE, text=True)
    try:
        assert udp.stdout.readline() == tcp.stdout.readline() == "ready\n"
        problems = not_tcp_only({"udp_user": udp.pid, "tcp_user": tcp.pid})
        assert problems == [f"udp_user (pid {udp.pid}) has 1 UDP sockets and 0 shared-memory mappings"]
    finally:
        udp.kill(), tcp.kill()
        udp.wait(), tcp.wait()


def test_a_uav_process_whose_link_went_silent_is_stopped_and_recorded(tmp_path):
    """secure.watch: of two UAV processes connected to a listener, the one whose link carries nothing
    for ``silent_s`` is SIGKILLed and recorded as ``dead_link``; the one whose link is live is left alone."""
    import socket
    import time
    from types import SimpleNamespace

    from uavtrack_tools.run.faultlog import FaultLog
    from uavtrack_tools.run.processes import Child, stop_all
    from uavtrack_tools.secure.links import established_tcp_links
    from uavtrack_tools.secure.profiles import Endpoint
    from uavtrack_tools.secure.watch import DeadLinkWatch

    try:
        established_tcp_links()
    except OSError as exc:
        pytest.skip(f"no sock_diag netlink here: {exc}")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    code = ("import socket, sys, time\n"
            f"s = socket.create_connection(('127.0.0.1', {port})); print('connected', flush=True)\n"
            "while True:\n"
            "    if sys.argv[1] == 'live': s.sendall(b'x')\n"
            "    time.sleep(0.05)\n")
    children = [Child(f"uav{i + 1}", [sys.executable, "-c", code, mode], tmp_path / f"uav{i + 1}.log")
                for i, mode in enumerate(["silent", "live"])]
    plan = SimpleNamespace(endpoints=[Endpoint("sim", "127.0.0.1", port), Endpoint("uav1", "127.0.0.1", None),
                                      Endpoint("uav2", "127.0.0.1", None)])
    faultlog, lines = FaultLog(2, 1.0), []
    watch = DeadLinkWatch(plan, faultlog, lines.append, silent_s=0.5, period_s=0.0)
    accepted = []
    try:
        for child in children:
            child.start(dict(os.environ))
            accepted.append(server.accept()[0])
        deadline = time.monotonic() + 20
        while children[0].alive() and time.monotonic() < deadline:
            watch.check(children, 3)
            time.sleep(0.1)
        assert not children[0].alive() and children[1].alive()
        assert faultlog.counts["dead_link"] == 1
        entry = faultlog.entries[0]
        assert entry["kind"] == "dead_link" and entry["node"] == "uav1" and "link to sim silent" in entry["action"]
        assert lines and "uav1" in lines[0]
    finally:
        stop_all(children)
        for s in accepted:
            s.close()
        server.close()


def test_a_node_process_waits_for_its_start_gate(tmp_path):
    """runtime.wait_for_start_gate: no variable, no wait; a gate file that appears releases it; one that
    never appears ends the process (exit 1) before anything of ROS exists."""
    import threading
    import time

    from uavtrack_msgs_py.runtime import START_AFTER_TIMEOUT_VARIABLE, START_AFTER_VARIABLE, wait_for_start_gate

    wait_for_start_gate({}, timeout_s=0.0)
    gate = tmp_path / "stage1"
    opener = threading.Timer(0.3, gate.touch)
    opener.start()
    started = time.monotonic()
    wait_for_start_gate({START_AFTER_VARIABLE: str(gate)}, timeout_s=30.0)
    assert gate.exists() and time.monotonic() - started >= 0.25
    with pytest.raises(SystemExit) as exc:
        wait_for_start_gate({START_AFTER_VARIABLE: str(tmp_path / "never")}, timeout_s=0.2)
    assert exc.value.code == 1
    # the time-out from the environment (a warm spare's is inf); one that is not a number: exit 2
    never = {START_AFTER_VARIABLE: str(tmp_path / "never")}
    with pytest.raises(SystemExit) as exc:
        wait_for_start_gate({**never, START_AFTER_TIMEOUT_VARIABLE: "0.1"})
    assert exc.value.code == 1
    with pytest.raises(SystemExit) as exc:
        wait_for_start_gate({**never, START_AFTER_TIMEOUT_VARIABLE: "soon"})
    assert exc.value.code == 2
