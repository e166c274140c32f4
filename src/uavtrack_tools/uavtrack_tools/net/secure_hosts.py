"""``run_multihost --secure``: the secure port plan across the harness's hosts.

Every process is pinned to its host's address (``secure.plan.endpoints``): its profile listens on that
address only and reaches each peer at the peer's host, and its certificate names the address (a host
refuses another's: ``uavtrack_msgs_py.hostcheck``). TCP has no multicast: discovery is the plan's
initial peers whatever ``--discovery`` says (which then only sets whether the bridge carries
multicast). A given ``--keystore`` is checked against the hosts before anything starts: a certificate
for every host, and none that names an address other than its host's. ``--firewall`` opens on each
listener's host its one TCP port, to the plan's addresses of the processes that connect to it, and
nothing else but loopback and the replies to its own connections.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

from uavtrack_tools.net import linkfaults
from uavtrack_tools.secure import keystore as ks
from uavtrack_tools.secure.plan import ORCHESTRATOR, endpoints, sources_of


def run_addresses(orchestrator_address: str, child_addresses: dict[str, str]) -> dict[str, str]:
    """Process name -> host address, the orchestrator's participant (``run_system``) first."""
    return {ORCHESTRATOR: orchestrator_address, **child_addresses}


def plan_endpoints(domain_id: int, addresses: dict[str, str]):
    """The run's secure plan as ``run_system`` makes it with these addresses."""
    return endpoints(domain_id, list(addresses), addresses)


def certificate_addresses(path: Path) -> list[str]:
    from cryptography import x509
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return []
    return [str(a) for a in san.get_values_for_type(x509.IPAddress)]


def check_keystore_for_hosts(keystore: Path, addresses: dict[str, str], hosts: dict[str, str]) -> None:
    """ValueError naming the host and the file: a certificate missing or unusable for a process of the
    run, or one that names an address other than its host's (an address plan that is not the hosts')."""
    for name, address in addresses.items():
        host = hosts[name]
        try:
            ks.check_keystore(keystore, [name])
        except ks.KeystoreError as exc:
            raise ValueError(f"--keystore: host {host} ({address}): {exc}") from exc
        named = certificate_addresses(ks.cert_path(keystore, name))
        if named and address not in named:
            raise ValueError(f"--keystore: host {host} is at {address}, but the certificate of {name} "
                             f"{ks.cert_path(keystore, name)} names {', '.join(named)}: the keystore's address "
                             f"plan is not the hosts' (make it with --address {name}={address} ...)")


def create_keystore(directory: Path, addresses: dict[str, str], extra: list[str]) -> Path:
    """A keystore for the run with each process's address, and certificates for ``extra`` names."""
    return ks.create_keystore(directory, [*addresses, *extra], addresses=addresses)


def allow_only_plan_ports(net, host: str, plan, name: str) -> list[dict]:
    """``host`` (process ``name``) accepts loopback, replies to its own connections and, if ``name``
    listens, TCP to its port from its peers' addresses; nothing else. The rules opened, as data."""
    linkfaults.iptables(net, host, "-A", "INPUT", "-i", "lo", "-j", "ACCEPT")
    linkfaults.iptables(net, host, "-A", "INPUT", "-m", "conntrack", "--ctstate", "ESTABLISHED,RELATED",
                        "-j", "ACCEPT")
    opened = []
    own = next(e for e in plan if e.name == name)
    if own.port is not None:
        for source in sources_of(plan, own):
            ipaddress.IPv4Address(source)
            linkfaults.iptables(net, host, "-A", "INPUT", "-p", "tcp", "-s", source, "--dport", str(own.port),
                                "-j", "ACCEPT")
            opened.append({"tcp_port": own.port, "from": source})
    linkfaults.iptables(net, host, "-P", "INPUT", "DROP")
    return opened
