"""Lossy and broken links on a ``netns.VirtualNetwork`` host, with iptables inside its namespace.

* ``drop_incoming(net, host, p)``: every packet the host receives is dropped with probability p
  (``iptables -A INPUT -m statistic --mode random --probability p -j DROP``); a counting rule
  before it gives the packets received, so the measured drop fraction can be reported.
* ``cut`` / ``restore``: every packet to or from the host is dropped, except on its loopback and
  to or from the ``keep`` addresses (chains ``UAVTRACK_CUT_IN`` / ``UAVTRACK_CUT_OUT`` first in
  INPUT / OUTPUT); ``restore`` removes them.

* ``allow_only_udp_ports(net, host, ports)``: the host accepts nothing but loopback and UDP to
  ``ports`` (a firewall that opens exactly the ports a deployment guide lists).

Needs the ``iptables`` command (Debian package ``iptables``); ``unavailable_reason()`` says when
it is missing.
"""

from __future__ import annotations

import shutil

from uavtrack_tools.net.netns import NetworkError, VirtualNetwork

CUT_IN, CUT_OUT = "UAVTRACK_CUT_IN", "UAVTRACK_CUT_OUT"


def unavailable_reason() -> str | None:
    if shutil.which("iptables") is None:
        return "the `iptables` command is not installed (Debian package iptables)"
    return None


def iptables(net: VirtualNetwork, host: str, *args: str, check: bool = True) -> str:
    result = net.run(host, ["iptables", "-w", *args], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise NetworkError(f"`iptables {' '.join(args)}` on {host} failed: {result.stderr.strip()}")
    return result.stdout


def drop_incoming(net: VirtualNetwork, host: str, probability: float) -> None:
    if not 0.0 < probability <= 1.0:
        raise ValueError(f"drop probability must be in (0, 1], got {probability}")
    iptables(net, host, "-A", "INPUT", "-m", "comment", "--comment", "uavtrack_count")
    iptables(net, host, "-A", "INPUT", "-m", "statistic", "--mode", "random", "--probability", repr(probability),
             "-j", "DROP")


def input_counts(net: VirtualNetwork, host: str) -> dict:
    """``{"received": packets that reached INPUT, "dropped": packets the random rule dropped}``."""
    counts = {"received": 0, "dropped": 0}
    for line in iptables(net, host, "-L", "INPUT", "-n", "-v", "-x").splitlines():
        fields = line.split()
        if not fields or not fields[0].isdigit():
            continue
        if "uavtrack_count" in line:
            counts["received"] += int(fields[0])
        elif "statistic" in line and "DROP" in fields:
            counts["dropped"] += int(fields[0])
    return counts


def cut(net: VirtualNetwork, host: str, keep: list[str] = ()) -> None:
    """Drop every packet to and from ``host`` except loopback and the ``keep`` addresses."""
    for chain, parent, lo, match in ((CUT_IN, "INPUT", "-i", "-s"), (CUT_OUT, "OUTPUT", "-o", "-d")):
        iptables(net, host, "-N", chain)
        iptables(net, host, "-A", chain, lo, "lo", "-j", "RETURN")
        for address in keep:
            iptables(net, host, "-A", chain, match, address, "-j", "RETURN")
        iptables(net, host, "-A", chain, "-j", "DROP")
        iptables(net, host, "-I", parent, "1", "-j", chain)


def restore(net: VirtualNetwork, host: str) -> None:
    """Undo ``cut`` (what is not there is skipped)."""
    for chain, parent in ((CUT_IN, "INPUT"), (CUT_OUT, "OUTPUT")):
        iptables(net, host, "-D", parent, "-j", chain, check=False)
        iptables(net, host, "-F", chain, check=False)
        iptables(net, host, "-X", chain, check=False)


def allow_only_udp_ports(net: VirtualNetwork, host: str, ports: list[int]) -> None:
    """Incoming: loopback and UDP to ``ports`` accepted, everything else dropped (policy DROP)."""
    iptables(net, host, "-A", "INPUT", "-i", "lo", "-j", "ACCEPT")
    for start in range(0, len(ports), 15):            # multiport takes at most 15 ports
        iptables(net, host, "-A", "INPUT", "-p", "udp", "-m", "multiport", "--dports",
                 ",".join(str(p) for p in ports[start:start + 15]), "-j", "ACCEPT")
    iptables(net, host, "-P", "INPUT", "DROP")
