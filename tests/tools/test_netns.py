"""The virtual network of the multi-host harness, without ROS: hosts reach each other over
the bridge, multicast crosses it only when enabled, everything is deleted afterwards, and the UDP-only
Fast DDS profile keeps uavtrack's timing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from uavtrack_tools.net import ddsnet, linkfaults, netns
from uavtrack_tools.ros.domains import FASTDDS_PROFILE

needs_netns = pytest.mark.skipif(netns.unavailable_reason() is not None,
                                 reason=f"virtual network unavailable: {netns.unavailable_reason()}")

RECEIVER = r"""
import socket, struct, sys
group, port, own = sys.argv[1], int(sys.argv[2]), sys.argv[3]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("", port))
s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, struct.pack("4s4s", socket.inet_aton(group),
             socket.inet_aton(own)))
s.settimeout(30)
print("ready", flush=True)
multicast = unicast = 0
while True:
    data = s.recv(100)
    if data == b"END":
        break
    multicast += data == b"M"
    unicast += data == b"U"
print(f"multicast={multicast} unicast={unicast}", flush=True)
"""

SENDER = r"""
import socket, sys
group, port, own, peer = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(own))
for _ in range(20):
    s.sendto(b"M", (group, port))
    s.sendto(b"U", (peer, port))
s.sendto(b"END", (peer, port))
"""


def exchange(net: netns.VirtualNetwork) -> str:
    """Host a sends 20 multicast and 20 unicast datagrams to host b, then END (unicast, after them on the
    same path); b's count of each."""
    group, port = "239.255.0.1", 17400
    a, b = net.hosts["a"], net.hosts["b"]
    receiver = subprocess.Popen([*b.exec_prefix(), sys.executable, "-c", RECEIVER, group, str(port), b.address],
                                stdout=subprocess.PIPE, text=True)
    try:
        assert receiver.stdout.readline().strip() == "ready"
        net.run("a", [sys.executable, "-c", SENDER, group, str(port), a.address, b.address], check=True, timeout=30)
        out, _ = receiver.communicate(timeout=30)
    finally:
        if receiver.poll() is None:
            receiver.kill()
            receiver.wait()
    return out.strip()


@needs_netns
@pytest.mark.parametrize("multicast", [True, False], ids=["multicast", "no-multicast"])
def test_hosts_talk_over_the_bridge_and_multicast_only_when_enabled(multicast):
    net = netns.VirtualNetwork(multicast=multicast)
    try:
        net.create()
        net.add_host("a")
        net.add_host("b")
        assert net.hosts["a"].address != net.hosts["b"].address
        assert exchange(net) == ("multicast=20 unicast=20" if multicast else "multicast=0 unicast=20")
        created = {net.hub, net.hosts["a"].netns, net.hosts["b"].netns}
        assert created <= set(netns.namespaces())
    finally:
        net.close()
    assert not created & set(netns.namespaces())


@needs_netns
def test_a_host_is_not_on_the_machines_network():
    with netns.VirtualNetwork() as net:
        net.add_host("a")
        links = net.run("a", ["ip", "-o", "link"], capture_output=True, text=True, check=True).stdout
        assert sorted(line.split(":")[1].strip().split("@")[0] for line in links.splitlines()) == ["eth0", "lo"]
        hub = subprocess.run(["ip", "-n", net.hub, "-o", "addr"], capture_output=True, text=True, check=True).stdout
        assert "inet " not in hub.replace("inet 127.0.0.1", "")   # the bridge has no address


@needs_netns
def test_namespaces_of_a_dead_harness_are_removed_as_stale():
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    name = f"uavtrack-{dead.pid}-orphan"
    subprocess.run(["ip", "netns", "add", name], check=True)
    try:
        removed = netns.remove_stale()
        assert name in removed and name not in netns.namespaces()
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_bad_host_names_are_refused_before_anything_is_built():
    net = netns.VirtualNetwork()
    for bad in ("Uav1", "a b", "x" * 40, ""):
        with pytest.raises(ValueError, match="host name"):
            net.add_host(bad)
    assert net.hosts == {}


def test_the_udp_only_profile_keeps_the_default_profile_and_turns_shared_memory_off(tmp_path):
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    profile = ET.parse(ddsnet.udp_only_profile(tmp_path / "p.xml", peers_range=6)).getroot()
    default = ET.parse(FASTDDS_PROFILE).getroot()
    rtps = profile.find("f:participant/f:rtps", ns)
    assert rtps.find("f:useBuiltinTransports", ns).text == "false"
    (transport,) = profile.findall("f:transport_descriptors/f:transport_descriptor", ns)
    assert transport.find("f:type", ns).text == "UDPv4"
    assert transport.find("f:maxInitialPeersRange", ns).text == "6"
    assert rtps.find("f:userTransports/f:transport_id", ns).text == transport.find("f:transport_id", ns).text
    # the default profile's discovery and writer settings, unchanged
    for path in ("f:participant/f:rtps/f:builtin", "f:data_writer"):
        assert ET.tostring(profile.find(path, ns)) == ET.tostring(default.find(path, ns))


def test_dds_ports_follow_the_rtps_port_mapping():
    for domain in (0, 42, 232):
        ports = ddsnet.dds_ports(domain, participants=3)
        assert ports["discovery_multicast"] == 7400 + 250 * domain
        assert ports["user_multicast"] == ports["discovery_multicast"] + 1
        assert ports["discovery_unicast"] == [ports["discovery_multicast"] + 10 + 2 * p for p in range(3)]
        assert ports["user_unicast"] == [u + 1 for u in ports["discovery_unicast"]]
        assert len(ddsnet.all_ports(domain, 3)) == 8

def test_ddsnet_prints_the_ports_and_writes_the_profile(tmp_path):
    out = subprocess.run([sys.executable, "-m", "uavtrack_tools.ddsnet", "42", "--participants", "2",
                          "--write-profile", str(tmp_path / "udp.xml")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == ddsnet.dds_ports(42, 2)
    assert '"discovery_unicast": [17910, 17912]' in out.stdout
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in (tmp_path / "udp.xml").read_text()
    bad = subprocess.run([sys.executable, "-m", "uavtrack_tools.ddsnet", "300"], capture_output=True, text=True)
    assert bad.returncode == 2 and "domain_id must be in [0, 232]" in bad.stderr


COUNTER = r"""
import select, socket, sys
socks = []
for port in sys.argv[1:]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("", int(port)))
    socks.append(s)
print("ready", flush=True)
counts = {s.getsockname()[1]: 0 for s in socks}
done = False
while not done:
    for s in select.select(socks, [], [], 30)[0]:
        data = s.recv(100)
        done = done or data == b"END"
        counts[s.getsockname()[1]] += data == b"X"
print(counts, flush=True)
"""


@needs_netns
@pytest.mark.skipif(linkfaults.unavailable_reason() is not None, reason=str(linkfaults.unavailable_reason()))
def test_the_port_firewall_lets_through_only_the_listed_udp_ports():
    with netns.VirtualNetwork() as net:
        net.add_host("a")
        b = net.add_host("b")
        linkfaults.allow_only_udp_ports(net, "b", [17411, 17413])
        receiver = subprocess.Popen([*b.exec_prefix(), sys.executable, "-c", COUNTER, "17411", "17412", "17413"],
                                    stdout=subprocess.PIPE, text=True)
        try:
            assert receiver.stdout.readline().strip() == "ready"
            send = ("import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
                    f"for p in (17411, 17412, 17413) * 10: s.sendto(b'X', ('{b.address}', p))\n"
                    f"s.sendto(b'END', ('{b.address}', 17413))")
            net.run("a", [sys.executable, "-c", send], check=True, timeout=30)
            out, _ = receiver.communicate(timeout=30)
        finally:
            if receiver.poll() is None:
                receiver.kill()
                receiver.wait()
    assert out.strip() == str({17411: 10, 17412: 0, 17413: 10})


LINK_CLIENT = r"""
import socket, sys, time
s = socket.create_connection((sys.argv[1], int(sys.argv[2]))); print("connected", flush=True)
while True:
    if sys.argv[3] != "silent":
        s.send(b"x" * 64)
    time.sleep(0.05)
"""


@needs_netns
@pytest.mark.skipif(linkfaults.unavailable_reason() is not None, reason=str(linkfaults.unavailable_reason()))
def test_the_dead_link_watch_sees_the_links_of_processes_on_other_hosts(tmp_path):
    """secure.watch from outside every host (as the harness's orchestrator is outside its UAVs' hosts): of
    three UAV processes connected across the bridge to a listener, the one whose link carries nothing is
    SIGKILLed and recorded, naming the listener; the live one, and the one whose host is cut off (it goes on
    sending, its data waiting unacknowledged: an outage, not a dead link), are left alone."""
    import time
    from types import SimpleNamespace

    from uavtrack_tools.run.faultlog import FaultLog
    from uavtrack_tools.run.processes import Child, stop_all
    from uavtrack_tools.secure.profiles import Endpoint
    from uavtrack_tools.secure.watch import DeadLinkWatch

    port = 24999
    server_code = ("import socket, time\ns = socket.socket(); s.bind(('0.0.0.0', %d)); s.listen()\n"
                   "print('listening', flush=True)\nconns = [s.accept()[0] for _ in range(3)]\n"
                   "while True:\n    for c in conns:\n        c.setblocking(False)\n"
                   "        try: c.recv(65536)\n        except OSError: pass\n    time.sleep(0.05)\n") % port
    with netns.VirtualNetwork() as net:
        server_host = net.add_host("base")
        for name in ("uav1", "uav2", "uav3"):
            net.add_host(name)
        server = subprocess.Popen([*server_host.exec_prefix(), sys.executable, "-c", server_code],
                                  stdout=subprocess.PIPE, text=True)
        children = [Child(name, [*net.hosts[name].exec_prefix(), sys.executable, "-c", LINK_CLIENT,
                                 server_host.address, str(port), mode], tmp_path / f"{name}.log")
                    for name, mode in (("uav1", "silent"), ("uav2", "live"), ("uav3", "cut"))]
        plan = SimpleNamespace(endpoints=[Endpoint("base_station", server_host.address, port),
                                          *(Endpoint(c.name, net.hosts[c.name].address, None) for c in children)])
        faultlog, lines = FaultLog(3, 1.0), []
        watch = DeadLinkWatch(plan, faultlog, lines.append, silent_s=1.0, period_s=0.0)
        try:
            assert server.stdout.readline().strip() == "listening"
            for child in children:
                child.start(dict(os.environ))
            deadline = time.monotonic() + 20
            while not all("connected" in c.log_path.read_text() for c in children if c.log_path.exists()) \
                    or not all(c.log_path.exists() for c in children):
                assert time.monotonic() < deadline
                time.sleep(0.05)
            linkfaults.cut(net, "uav3")
            deadline = time.monotonic() + 20
            while children[0].alive() and time.monotonic() < deadline:
                watch.check(children, 3)
                time.sleep(0.1)
            cut_since = time.monotonic()
            while time.monotonic() - cut_since < 1.5:      # the cut link silent longer than silent_s too
                watch.check(children, 3)
                time.sleep(0.1)
            assert not children[0].alive() and children[1].alive() and children[2].alive()
            assert faultlog.counts["dead_link"] == 1
            entry = faultlog.entries[0]
            assert entry["node"] == "uav1" and "link to base_station silent" in entry["action"], entry
            assert os.readlink(f"/proc/{children[1].pid}/ns/net") != os.readlink("/proc/self/ns/net")
        finally:
            stop_all(children)
            server.kill()
            server.wait()
