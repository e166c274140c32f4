"""``uavtrack keystore create DIR`` (code: ``secure``): a keystore, each process's profile and environment, for a
secure graph started by hand (or by ``run_system --keystore DIR/keystore``)."""

from __future__ import annotations

import ipaddress
import os
import shlex
from pathlib import Path

from uavtrack_tools.argtypes import name_address
from uavtrack_tools.cli.common import add_verbs
from uavtrack_tools.ros.layout import process_names
from uavtrack_tools.secure.plan import ORCHESTRATOR, TOOL, SecureSetupError, plan_secure_graph

GROUP = "keystore"
HELP = "the secure transport: create"


def register(group, common) -> None:
    subparsers = add_verbs(group)
    create = subparsers.add_parser(
        "create", parents=[common], help="create a CA, a certificate per process and their TLS profiles",
        description="Create DIR/keystore (a new CA; one private key, mode 0600, and certificate per process), "
                    "DIR/transport/<name>.xml (each process's Fast DDS profile: TCPv4 + TLS only, its "
                    "listening port if it listens (run_system, sim, base_station, tool) and the peers it connects to) and DIR/env/<name>.env (the variables to "
                    "export before starting that process). Processes: run_system, sim, uav1..uavN or "
                    "fleet1..fleetK, base_station, tool (for the uavtrack command itself).")
    create.add_argument("directory", type=Path, metavar="DIR")
    create.add_argument("--uavs", type=int, default=2, help="number of UAVs")
    create.add_argument("--uav-processes", type=int, default=None, metavar="K",
                        help="as run_system's: fleet processes fleet1..fleetK when K < N")
    create.add_argument("--address", type=name_address, action="append", default=[], metavar="NAME=ADDRESS",
                        help="the IPv4 address of process NAME's host: a listener (run_system, sim, base_station, "
                             "tool) is reached there, and NAME's certificate names it (another host refuses it); "
                             "repeatable. Unpinned processes are at --default-address, but for tool once any "
                             "process is pinned: it may then run on any host of the plan")
    create.add_argument("--default-address", default="127.0.0.1", metavar="ADDRESS")
    create.set_defaults(handler=_create)


def _create(args, parser) -> int:
    if args.uavs < 1 or (args.uav_processes is not None and not 1 <= args.uav_processes <= args.uavs):
        parser.error("--uavs must be at least 1 and --uav-processes in [1, N]")
    domain_id = getattr(args, "domain_id", None)
    domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0")) if domain_id is None else domain_id
    directory = args.directory
    if directory.exists() and any(directory.iterdir()):
        parser.error(f"{directory} exists and is not empty")
    names = [ORCHESTRATOR, *process_names(args.uavs, args.uav_processes), TOOL]
    addresses = dict(args.address)
    unknown = sorted(set(addresses) - set(names))
    if unknown:
        parser.error(f"--address for {unknown}: no such process in this graph ({', '.join(names)})")
    for name, address in addresses.items():
        try:
            ipaddress.IPv4Address(address)
        except ValueError:
            parser.error(f"--address {name}={address}: not an IPv4 address")
    try:
        plan = plan_secure_graph(directory, domain_id, names, check_ports=False, addresses=addresses,
                                 default_address=args.default_address)
        plan.write()
    except SecureSetupError as exc:
        parser.error(str(exc))
    (directory / "env").mkdir()
    for endpoint in plan.endpoints:
        env = {"ROS_DOMAIN_ID": str(domain_id), **plan.env(endpoint.name)}
        (directory / "env" / f"{endpoint.name}.env").write_text(
            "".join(f"export {k}={shlex.quote(v)}\n" for k, v in env.items()))
    print(f"keystore {plan.keystore.resolve()} (CA {plan.keystore.resolve() / 'ca.pem'}), domain {domain_id}")
    for endpoint in plan.endpoints:
        where = (f"listens on {endpoint.address or 'any host'}:{endpoint.port}" if endpoint.port is not None
                 else "connects to the listeners")
        print(f"  {endpoint.name:<14} {where:<30} source {(directory / 'env' / (endpoint.name + '.env')).resolve()}")
    return 0
