"""A virtual network of hosts on one machine: one Linux network namespace per host, each with its own
IPv4 address on one bridge, joined by veth pairs. Nothing of the command it runs is known here.

Layout (``VirtualNetwork()`` in process 1234: prefix ``uavtrack-1234``, hosts added in order):

* ``<prefix>-hub``: holds the bridge ``br0`` and the host ends ``h1, h2, ...`` of the veth pairs;
  it has no address and is not connected to the machine's own network, so nothing sent on the
  virtual network (multicast discovery included) ever leaves it, and two networks with the same
  subnet never meet.
* ``<prefix>-<host>``: ``lo`` and ``eth0`` with ``<subnet>.<index + 1>/24`` and a multicast route.

With ``multicast=False`` the bridge carries no multicast at all (snooping off, flooding of
multicast off on every port): the hosts then find each other only through explicit peers.

A host shares the machine's file system and /dev/shm, so the *command* must be told to use the
network only (for Fast DDS: ``ddsprofile.udp_only_profile``). ``close()`` deletes every namespace
(their veths and the bridge with them); it runs on exit of the ``with`` block whatever the cause,
and ``remove_stale`` deletes the namespaces of a harness that was SIGKILLed.

Needs root and iproute2's ``ip``; ``unavailable_reason()`` says why it cannot run here.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
from dataclasses import dataclass

CLONE_NEWNET = 0x40000000
NETNS_DIR = "/run/netns"
SUBNET = "10.77.0"
_HOST_NAME = re.compile(r"^[a-z][a-z0-9_]{0,30}$")


class NetworkError(RuntimeError):
    """A command that builds or changes the virtual network failed (its stderr is in the message)."""


def unavailable_reason() -> str | None:
    """Why a virtual network cannot be built here (None: it can)."""
    if os.geteuid() != 0:
        return "network namespaces need root (euid is not 0)"
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed"
    return None


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    """``ip ARGS`` (NetworkError naming the command and its stderr when ``check`` and it fails)."""
    result = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and result.returncode != 0:
        raise NetworkError(f"`ip {' '.join(args)}` failed: {result.stderr.strip()}")
    return result


def namespaces() -> list[str]:
    """The named network namespaces of the machine."""
    out = ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(stem: str = "uavtrack") -> list[str]:
    """Delete the namespaces ``<stem>-<pid>-*`` whose creating process ``pid`` is gone; their names."""
    removed = []
    for name in namespaces():
        m = re.match(rf"^{re.escape(stem)}-([0-9]+)-", name)
        if m and not _pid_alive(int(m.group(1))):
            ip("netns", "del", name, check=False)
            removed.append(name)
    return removed


@dataclass(frozen=True)
class Host:
    name: str
    netns: str
    address: str

    def exec_prefix(self) -> list[str]:
        """The argv prefix that runs a command inside this host's namespace."""
        return ["ip", "netns", "exec", self.netns]


class VirtualNetwork:
    """Hosts on a private bridge (see the module docstring). Use as a context manager."""

    def __init__(self, stem: str = "uavtrack", subnet: str = SUBNET, multicast: bool = True):
        self.stem, self.prefix = stem, f"{stem}-{os.getpid()}"
        self.subnet, self.multicast = subnet, multicast
        self.hub = f"{self.prefix}-hub"
        self.hosts: dict[str, Host] = {}
        self._created: list[str] = []

    @staticmethod
    def address_at(subnet: str, index: int) -> str:
        """The address of the host added ``index``-th (0: the first) on ``subnet``."""
        return f"{subnet}.{index + 1}"

    def __enter__(self) -> "VirtualNetwork":
        self.create()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _netns_add(self, name: str) -> None:
        ip("netns", "add", name)
        self._created.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def create(self) -> None:
        """The hub namespace and its bridge."""
        reason = unavailable_reason()
        if reason:
            raise NetworkError(reason)
        remove_stale(self.stem)
        try:
            self._netns_add(self.hub)
            ip("-n", self.hub, "link", "add", "br0", "type", "bridge")
            if not self.multicast:
                ip("-n", self.hub, "link", "set", "br0", "type", "bridge", "mcast_snooping", "0")
            ip("-n", self.hub, "link", "set", "br0", "up")
        except BaseException:
            self.close()
            raise

    def add_host(self, name: str) -> Host:
        """A new host: its namespace, a veth pair into the bridge, the next address of the subnet."""
        if not _HOST_NAME.match(name):
            raise ValueError(f"host name {name!r}: expected lower-case letters, digits and _ (at most 31)")
        if name in self.hosts:
            raise ValueError(f"host {name!r} exists already")
        index = len(self.hosts) + 1
        if index > 253:
            raise ValueError("at most 253 hosts on one /24 subnet")
        netns, port = f"{self.prefix}-{name}", f"h{index}"
        host = Host(name, netns, self.address_at(self.subnet, index - 1))
        try:
            self._netns_add(netns)
            ip("-n", self.hub, "link", "add", port, "type", "veth", "peer", "name", "eth0", "netns", netns)
            ip("-n", self.hub, "link", "set", port, "master", "br0")
            if not self.multicast:
                ip("-n", self.hub, "link", "set", port, "type", "bridge_slave", "mcast_flood", "off")
            ip("-n", self.hub, "link", "set", port, "up")
            ip("-n", netns, "addr", "add", f"{host.address}/24", "dev", "eth0")
            ip("-n", netns, "link", "set", "eth0", "up")
            ip("-n", netns, "route", "add", "224.0.0.0/4", "dev", "eth0")
        except BaseException:
            self.close()
            raise
        self.hosts[name] = host
        return host

    def addresses(self) -> list[str]:
        return [h.address for h in self.hosts.values()]

    def run(self, host: str, argv: list[str], **kwargs) -> subprocess.CompletedProcess:
        """``argv`` inside ``host``'s namespace (``subprocess.run`` keyword arguments pass through)."""
        return subprocess.run([*self.hosts[host].exec_prefix(), *argv], **kwargs)

    def describe(self) -> dict:
        """The network as JSON-ready data (for a run directory and for tests)."""
        return {"hub": self.hub, "multicast": self.multicast,
                "hosts": {h.name: {"netns": h.netns, "address": h.address} for h in self.hosts.values()}}

    def close(self) -> None:
        """Delete every namespace this network created (idempotent; a live process inside one keeps
        that namespace alive until it exits, but its name and links are gone)."""
        while self._created:
            ip("netns", "del", self._created.pop(), check=False)
        self.hosts.clear()


def enter(host: Host) -> None:
    """Move the calling thread (call it from the main thread before any other starts: threads
    inherit it) into ``host``'s network namespace, as ``ip netns exec`` does for a new process."""
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(os.path.join(NETNS_DIR, host.netns), os.O_RDONLY)
    try:
        if libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise NetworkError(f"setns into {host.netns} failed: {os.strerror(err)}")
    finally:
        os.close(fd)
