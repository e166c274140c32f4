"""The secure transport of one graph: which process listens where, who connects to whom, and the
files and environment each process gets.

Two kinds of process. A *listener* (the orchestrator ``run_system``, the sim, the base station, and
``tool``, the ``uavtrack`` command run by hand) has a port: listener i listens on
``PORT_BASE + PORTS_PER_DOMAIN * domain_id + i`` (below Linux's ephemeral range; domain ids are
claimed machine-wide, so concurrent runs never share a port) and connects to every listener
before it. A *connector* (a UAV or fleet process) has no port and connects to every listener.
So each pair of processes that talk is in exactly one side's initial peers, and UAV processes,
which do not talk to each other, are not connected to each other.

Why the UAV processes do not listen: a process killed with SIGKILL and started again on the same
port got no message for as long as it was watched (15 s; Fast DDS's peers keep the dead
connection under that locator), while one with no port of its own reconnects at once. A UAV
process is the one the orchestrator respawns.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_tools.secure import keystore as ks
from uavtrack_tools.secure.profiles import SECURE_DISCOVERY_RANGE, Endpoint, openssl_config_text, profile_xml, tls_block

PORT_BASE, PORTS_PER_DOMAIN = 20000, 50
ORCHESTRATOR, TOOL = "run_system", "tool"
#: the processes that listen (the others connect to them)
LISTENERS = (ORCHESTRATOR, "sim", "base_station", TOOL)
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
OPENSSL_FILE = "openssl.cnf"


class SecureSetupError(ValueError):
    """The secure transport cannot be set up (a bad keystore, a port in use, too many processes)."""


def port_of(domain_id: int, index: int) -> int:
    return PORT_BASE + PORTS_PER_DOMAIN * domain_id + index


def endpoints(domain_id: int, names: list[str], addresses: dict[str, str] | None = None,
              default_address: str = "127.0.0.1") -> list[Endpoint]:
    """The listeners among ``names`` first (in ``LISTENERS`` order, each with its port), then the
    connectors (port None) in the order given. A process named in ``addresses`` is pinned to its
    address; the others are at ``default_address``, but for ``tool`` once any process is pinned: its
    address is then None, any host of the plan (``peers_of`` looks for it at each)."""
    addresses = addresses or {}

    def endpoint(name: str, port: int | None) -> Endpoint:
        if name in addresses:
            return Endpoint(name, addresses[name], port, pinned=True)
        return Endpoint(name, None if name == TOOL and addresses else default_address, port)

    listeners = [n for n in LISTENERS if n in names]
    eps = [endpoint(n, port_of(domain_id, i)) for i, n in enumerate(listeners)]
    return eps + [endpoint(n, None) for n in names if n not in listeners]


def peers_of(plan_endpoints: list[Endpoint], own: Endpoint) -> list[Endpoint]:
    """Whom ``own`` connects to: the listeners before it (a listener), every listener (a connector);
    a listener on any host (address None) at every address of the plan."""
    listeners = [e for e in plan_endpoints if e.port is not None]
    chosen = listeners[:listeners.index(own)] if own.port is not None else listeners
    hosts = list(dict.fromkeys(e.address for e in plan_endpoints if e.address is not None))
    return [p for e in chosen for p in ([e] if e.address is not None else
                                        [Endpoint(e.name, address, e.port) for address in hosts])]


def sources_of(plan_endpoints: list[Endpoint], listener: Endpoint) -> list[str]:
    """The addresses that connect to ``listener``'s port: those of the processes whose peers it is
    (what a firewall in front of it lets in)."""
    return sorted({e.address for e in plan_endpoints if e is not listener and e.address is not None
                   and any(p.name == listener.name for p in peers_of(plan_endpoints, e))})


def start_stages(plan_endpoints: list[Endpoint]) -> list[list[str]]:
    """The order a graph's processes start in: every connector at once, then the listeners one by one
    from the last to the first (``run_system``, the first, joins after them all), each stage once the one
    before holds its DDS participant.

    Why: every process then connects only to listeners that are not listening yet, so its first TCP
    attempt is refused and the link forms on Fast DDS's retry. The first attempt at a listener that is
    already up can leave the link dead for good (Fast DDS 2.14.5, still in its master): the channel
    connects, then its logical port is queued; if the TLS handshake and the bind request complete in
    between (the connecting thread preempted for ~2 ms, common on a loaded machine), the bind response
    finds no queued port and is dropped, and the channel stays "waiting for the bind response" with no
    timeout. A retry queues the ports before it connects. Seen as a secure start-up that never completed,
    about 1 run in 15 at load 9 on 2 cores (a TCP capture: handshake, bind request, bind response, then
    nothing on that link)."""
    connectors = [e.name for e in plan_endpoints if e.port is None]
    listeners = [e.name for e in plan_endpoints if e.port is not None and e.name != ORCHESTRATOR]
    return [stage for stage in [connectors, *([name] for name in reversed(listeners))] if stage]


def check_port_free(endpoint: Endpoint) -> None:
    """SecureSetupError unless this host can listen on the endpoint's address and port."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((endpoint.address, endpoint.port))
        except OSError as exc:
            raise SecureSetupError(f"TCP port {endpoint.port} on {endpoint.address} for {endpoint.name} cannot be "
                                   f"used: {exc.strerror}") from exc


@dataclass
class SecurePlan:
    """Where everything goes: ``keystore`` (certificates), ``directory`` (profiles, OpenSSL config)."""

    keystore: Path
    directory: Path
    endpoints: list[Endpoint]
    created_keystore: bool = False
    written: list[Path] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.endpoints]

    def profile_path(self, name: str) -> Path:
        return self.directory / f"{name}.xml"

    def env(self, name: str) -> dict[str, str]:
        """The variables process ``name`` runs with (on top of its ROS_DOMAIN_ID)."""
        profile = str(self.profile_path(name).resolve())
        return {**{v: profile for v in PROFILE_VARIABLES}, "OPENSSL_CONF": str((self.directory / OPENSSL_FILE).resolve()),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": SECURE_DISCOVERY_RANGE}

    def write(self) -> "SecurePlan":
        """Create the keystore (unless given), then each process's profile and the OpenSSL config."""
        if self.created_keystore:
            ks.create_keystore(self.keystore, self.names,
                               addresses={e.name: e.address for e in self.endpoints if e.pinned})
        self.directory.mkdir(parents=True, exist_ok=True)
        keystore = self.keystore.resolve()
        for own in self.endpoints:
            tls = tls_block(ks.key_path(keystore, own.name), ks.cert_path(keystore, own.name), keystore / ks.CA_FILE)
            path = self.profile_path(own.name)
            interface = own.address if own.pinned and not own.address.startswith("127.") else None
            path.write_text(profile_xml(own, peers_of(self.endpoints, own), tls, interface))
            self.written.append(path)
        (self.directory / OPENSSL_FILE).write_text(openssl_config_text())
        return self

    def start_stages(self) -> list[list[str]]:
        return start_stages(self.endpoints)

    def summary(self) -> dict:
        return {"transport": "TCPv4+TLS", "keystore": str(self.keystore), "profiles": str(self.directory),
                "ports": {e.name: e.port for e in self.endpoints if e.port is not None},
                "addresses": {e.name: e.address for e in self.endpoints},
                "connect_only": [e.name for e in self.endpoints if e.port is None]}


def plan_secure_graph(directory: Path, domain_id: int, names: list[str], keystore: Path | None = None,
                      addresses: dict[str, str] | None = None, check_ports: bool = True,
                      default_address: str = "127.0.0.1") -> SecurePlan:
    """A checked plan (nothing written yet): ``keystore`` None makes a new one in ``directory/keystore``
    at ``write``; a given one must hold a usable certificate for every name. ``addresses``: the
    processes pinned to a host (``endpoints``). SecureSetupError otherwise."""
    eps = endpoints(domain_id, names, addresses, default_address)
    if keystore is not None:
        try:
            ks.check_keystore(keystore, names)
        except ks.KeystoreError as exc:
            raise SecureSetupError(f"--keystore: {exc}") from exc
    if check_ports:
        for e in eps:
            if e.port is not None and e.address is not None:
                check_port_free(e)
    directory = Path(directory)
    return SecurePlan(keystore=Path(keystore) if keystore is not None else directory / "keystore",
                      directory=directory / "transport", endpoints=eps, created_keystore=keystore is None)


def plan_for_run(run_dir: Path, domain_id: int, child_names: list[str], keystore: Path | None,
                 addresses: dict[str, str] | None = None) -> SecurePlan:
    """run_system's plan: its own participant first, then the children in start order. With
    ``addresses`` (every process on a host of its own: ``net.multihost``) the ports are not checked
    here: they are on the other hosts, each a new network namespace."""
    return plan_secure_graph(Path(run_dir) / "secure", domain_id, [ORCHESTRATOR, *child_names], keystore,
                             addresses, check_ports=not addresses)
