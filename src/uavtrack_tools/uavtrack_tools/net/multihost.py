"""``run_multihost``: the orchestrator's run with every process on a host of its own.

Each child of the run (sim, each UAV or fleet process, base_station) and the orchestrator itself
(its monitor and recorder) get a network namespace with its own address on one bridge
(``netns.VirtualNetwork``); the orchestrator starts each node through the namespace's
``ip netns exec`` prefix (its ``launcher`` hook) and is itself moved into the ``orchestrator``
host before rclpy starts. Nothing is shared but the network: every process uses the UDP-only
Fast DDS profile (``ddsnet``), so no shared memory is used between hosts.

Discovery: ``multicast`` (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), or ``static-peers`` (the
bridge carries no multicast; ``ROS_STATIC_PEERS`` lists every host's address). ``--secure``: TLS over
TCP only, every process pinned to its host's address in the port plan (``secure_hosts``).
``--rogue KIND``: a host that is not part of the run, running a rogue participant through it
(``rogues``); its counts go to network.json's ``rogues``.
Link faults (``linkfaults``, iptables): ``--drop HOST:P`` drops each packet HOST receives with
probability P for the whole run; ``--cut HOST@STEP+N`` cuts HOST off from every host but the sim's
once STEP steps are complete, for N steps (the sim stands for the physical world: a UAV's clock
and the target's echo do not travel over the radio link, so a cut-off UAV still flies).

The network is always deleted at the end, on failure, SIGINT or SIGTERM too; the run directory
gets ``network.json`` (hosts, addresses, link faults and their packet counts) and summary.json a
``network`` section. Exit codes are run_system's.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_core.files import write_json_atomic
from uavtrack_core.scenario import ScenarioError
from uavtrack_tools.net import linkfaults, netns, rogues, secure_hosts
from uavtrack_tools.net.ddsnet import all_ports, udp_only_profile
from uavtrack_tools.ros.domains import PROFILE_VARIABLES, claim_domain_id
from uavtrack_tools.run.layout import node_commands
from uavtrack_tools.run.options import EXIT_USAGE, build_parser, configure
from uavtrack_tools.run.system import SystemRun, exit_if_stuck
from uavtrack_tools.secure.plan import ORCHESTRATOR

ORCHESTRATOR_HOST = "orchestrator"
PEERS_RANGE = 4   # participants per host probed at a static peer's address (and given DDS ports by --firewall)
DROP_SPEC = re.compile(r"^([a-z_0-9]+):([0-9.eE+-]+)$")
CUT_SPEC = re.compile(r"^([a-z_0-9]+)@([0-9]+)\+([0-9]+)$")


@dataclass
class Cut:
    host: str
    step: int
    steps: int
    events: list = field(default_factory=list)


def build_multihost_parser():
    p = build_parser()
    p.prog = "run_multihost.py"
    p.description = ("Run the uavtrack graph with every process (the sim, each UAV or fleet process, the base "
                     "station, the orchestrator) in its own network namespace with its own address on one "
                     "bridge: nothing shared but the network. Needs root and iproute2; link faults need "
                     "iptables. Every run_system option applies (--discovery-range is always SUBNET; with "
                     "--secure every process listens on its host's address and reaches its peers at theirs).")
    g = p.add_argument_group("network")
    g.add_argument("--discovery", choices=("multicast", "static-peers"), default="multicast",
                   help="multicast: SUBNET discovery on the bridge; static-peers: no multicast on the bridge, "
                        "ROS_STATIC_PEERS = every host's address. With --secure (TCP has no multicast) the "
                        "processes always find each other at the port plan's addresses, and this only says "
                        "whether the bridge carries multicast")
    g.add_argument("--rogue", action="append", default=[], choices=rogues.KINDS, metavar="KIND",
                   help="add a host that is not part of the run, running a rogue participant of KIND from before "
                        "the run until after it; what it received and published goes to network.json "
                        f"(KIND: {', '.join(rogues.KINDS)}; the TCP kinds need --secure); repeatable")
    g.add_argument("--drop", action="append", default=[], metavar="HOST:P",
                   help="drop each packet HOST receives with probability P (HOST: sim, base_station, uavK, "
                        "fleetK, orchestrator; uavK means the process hosting it); repeatable")
    g.add_argument("--cut", action="append", default=[], metavar="HOST@STEP+N",
                   help="cut HOST off from every host but the sim's after STEP steps, for N steps; repeatable")
    g.add_argument("--firewall", action="store_true",
                   help="every host accepts only loopback and UDP to the domain's DDS ports (the ports the "
                        "deployment guide (docs/deployment.md) lists), as a check that they are enough; with "
                        "--secure only each listener's TCP port, from the plan's addresses of its peers")
    return p


def resolve_host(name: str, children) -> str:
    """A host name of the run: a child's name, ``orchestrator``, or ``uavK`` -> the process hosting UAV K."""
    if name == ORCHESTRATOR_HOST or any(c.name == name for c in children):
        return name
    m = re.match(r"^uav([1-9][0-9]*)$", name)
    if m:
        for c in children:
            if int(m.group(1)) - 1 in c.uavs:
                return c.name
    raise ValueError(f"unknown host {name!r}: expected one of {ORCHESTRATOR_HOST}, "
                     + ", ".join(c.name for c in children))


def parse_faults(args, scenario, children) -> tuple[dict[str, float], list[Cut]]:
    drops, cuts = {}, []
    for spec in args.drop:
        m = DROP_SPEC.match(spec)
        if not m:
            raise ValueError(f"--drop {spec!r}: expected HOST:P, e.g. uav1:0.05")
        p = float(m.group(2))
        if not 0.0 < p <= 1.0:
            raise ValueError(f"--drop {spec!r}: P must be in (0, 1]")
        drops[resolve_host(m.group(1), children)] = p
    for spec in args.cut:
        m = CUT_SPEC.match(spec)
        if not m:
            raise ValueError(f"--cut {spec!r}: expected HOST@STEP+N, e.g. uav1@30+20")
        step, n = int(m.group(2)), int(m.group(3))
        if not (1 <= step < scenario.steps and n >= 1):
            raise ValueError(f"--cut {spec!r}: STEP must be in [1, {scenario.steps - 1}] and N at least 1")
        host = resolve_host(m.group(1), children)
        if host == "sim":
            raise ValueError(f"--cut {spec!r}: the sim is the world every host keeps")
        cuts.append(Cut(host, step, n))
    return drops, cuts


class CutScheduler(threading.Thread):
    """Applies and lifts the cuts as the run's estimates come in (polls every 10 ms)."""

    def __init__(self, net, run: SystemRun, cuts: list[Cut], keep: list[str]):
        super().__init__(daemon=True)
        self.net, self.run_, self.cuts, self.keep = net, run, cuts, keep
        self.stopping = threading.Event()
        self.errors: list[str] = []

    def steps_done(self) -> int:
        collector = self.run_.collector
        return -1 if collector is None else collector.steps_completed

    def run(self) -> None:
        pending = list(self.cuts)
        active: list[Cut] = []
        while (pending or active) and not self.stopping.wait(0.01):
            done = self.steps_done()
            for c in [c for c in pending if done >= c.step]:
                pending.remove(c)
                self.apply(c, "cut", done, functools.partial(linkfaults.cut, self.net, c.host, self.keep))
                active.append(c)
            for c in [c for c in active if done >= c.step + c.steps]:
                active.remove(c)
                self.apply(c, "restored", done, functools.partial(linkfaults.restore, self.net, c.host))

    def apply(self, c: Cut, what: str, done: int, action) -> None:
        try:
            action()
            c.events.append({"event": what, "after_step": done, "unix_s": time.time()})
            print(f"run_multihost: {c.host} {what} after step {done}", file=sys.stderr)
        except Exception as exc:   # the run goes on; the failure is reported
            self.errors.append(f"{what} {c.host}: {exc}")

    def stop(self) -> None:
        self.stopping.set()
        if self.is_alive():
            self.join(timeout=2.0)


def multihost_environment(discovery: str, addresses: list[str], profile: Path | None) -> None:
    """This process's environment (inherited by the orchestrator's children): the UDP-only profile and,
    for static peers, every host's address; with ``profile`` None (secure: each process's TLS profile is
    the run's to give) neither."""
    for name in PROFILE_VARIABLES:
        if profile is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = str(profile)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    if discovery == "static-peers" and profile is not None:
        os.environ["ROS_STATIC_PEERS"] = ";".join(addresses)
    else:
        os.environ.pop("ROS_STATIC_PEERS", None)


def usage(text: str) -> int:
    print(f"run_multihost: error: {text}", file=sys.stderr)
    return EXIT_USAGE


@dataclass
class Setup:
    """What ``validate`` checked before anything starts: the hosts of the run (in the order their addresses
    are given), the faults, the rogues, and with --secure each process's address in the port plan."""

    args: object
    scenario: object
    children: list
    drops: dict
    cuts: list
    hosts: dict[str, str]                 # run host -> its address on the bridge
    secure: dict[str, str] | None         # secure plan: process name -> address
    rogue_kinds: list[str]


def validate(argv) -> Setup | int:
    """The checked command line (an exit code on bad input: nothing started, nothing written)."""
    args = build_multihost_parser().parse_args(argv)
    args.discovery_range = "SUBNET"
    reason = netns.unavailable_reason()
    if reason:
        return usage(reason)
    try:
        scenario = configure(args)
    except ScenarioError as exc:
        return usage(str(exc))
    children = node_commands(scenario, Path("params.yaml"), Path("."), 0, args.uav_processes)
    try:
        drops, cuts = parse_faults(args, scenario, children)
    except ValueError as exc:
        return usage(str(exc))
    if (drops or cuts or args.firewall) and linkfaults.unavailable_reason():
        return usage(linkfaults.unavailable_reason())
    kinds = list(dict.fromkeys(args.rogue))
    if not args.secure and set(kinds) & set(rogues.TCP_KINDS):
        return usage(f"--rogue {', '.join(k for k in kinds if k in rogues.TCP_KINDS)}: the TCP rogues try the "
                     f"secure port plan's listeners: they need --secure")
    names = [ORCHESTRATOR_HOST, *(c.name for c in children)]
    hosts = {name: netns.VirtualNetwork.address_at(netns.SUBNET, i) for i, name in enumerate(names)}
    secure = None
    if args.secure:
        secure = secure_hosts.run_addresses(hosts[ORCHESTRATOR_HOST], {c.name: hosts[c.name] for c in children})
        if args.keystore is not None:
            host_of = {name: ORCHESTRATOR_HOST if name == ORCHESTRATOR else name for name in secure}
            try:
                secure_hosts.check_keystore_for_hosts(args.keystore, secure, host_of)
            except ValueError as exc:
                return usage(str(exc))
    return Setup(args, scenario, children, drops, cuts, hosts, secure, kinds)


def build_network(setup: Setup, net, workdir: Path) -> dict:
    """The hosts, the firewall and the drops; the profile (plain) or the keystore (secure, if the rogues
    need one of the run's CA). What network.json records of it."""
    args = setup.args
    net.create()
    for name, address in setup.hosts.items():
        if net.add_host(name).address != address:
            raise netns.NetworkError(f"host {name} got {net.hosts[name].address}, not the planned {address}")
    described = {}
    for host, p in setup.drops.items():        # first: the firewall's accepts below would pass them by
        linkfaults.drop_incoming(net, host, p)
    if args.firewall and setup.secure is not None:
        plan = secure_hosts.plan_endpoints(args.domain_id, setup.secure)
        described["firewall"] = {
            host: secure_hosts.allow_only_plan_ports(net, host, plan, ORCHESTRATOR if host == ORCHESTRATOR_HOST else host)
            for host in setup.hosts}
    elif args.firewall:
        ports = all_ports(args.domain_id, PEERS_RANGE)
        for host in setup.hosts:
            linkfaults.allow_only_udp_ports(net, host, ports)
    profile = None
    if setup.secure is None:
        profile = udp_only_profile(workdir / "fastdds_udp_profile.xml", PEERS_RANGE)
    elif "tls_unlisted" in setup.rogue_kinds and args.keystore is None:
        args.keystore = secure_hosts.create_keystore(workdir / "keystore", setup.secure, [rogues.UNLISTED_NAME])
    multihost_environment(args.discovery, list(setup.hosts.values()), profile)
    return dict(described, profile=profile)


def start_rogues(setup: Setup, net, workdir: Path) -> list:
    """The rogue hosts and their participants, each ready before the run starts."""
    started = []
    listeners = ([e for e in secure_hosts.plan_endpoints(setup.args.domain_id, setup.secure) if e.port is not None]
                 if setup.secure is not None else [])
    base = dict(os.environ, ROS_DOMAIN_ID=str(setup.args.domain_id))
    for kind in setup.rogue_kinds:
        host = net.add_host(rogues.host_name(kind))
        env = rogues.environment(kind, base, workdir, listeners, list(setup.hosts.values()), setup.args.keystore)
        started.append(rogues.launch(kind, host, env, workdir, setup.scenario.steps))
    return started


def run(argv=None) -> int:
    setup = validate(argv)
    if isinstance(setup, int):
        return setup
    args = setup.args
    try:   # claimed here: the firewall's ports depend on it (the run then uses it as given)
        claim = claim_domain_id(args.domain_id)
    except RuntimeError as exc:
        return usage(str(exc))
    args.domain_id = claim.domain_id

    def on_term(signum, _frame):          # during set-up and tear-down: unwind through the finally
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, on_term)
    workdir = Path(tempfile.mkdtemp(prefix="uavtrack-multihost-"))
    net = netns.VirtualNetwork(multicast=args.discovery == "multicast")
    scheduler = system = None
    started_rogues, code, described = [], 130, {}
    try:
        built = build_network(setup, net, workdir)
        profile = built.pop("profile")
        described = dict(net.describe(), discovery=args.discovery, drops=setup.drops, **built)
        if setup.secure is not None:
            described["discovery"] = f"the secure port plan's addresses (bridge: {args.discovery})"
        started_rogues = start_rogues(setup, net, workdir)
        rogues.wait_ready(started_rogues)
        netns.enter(net.hosts[ORCHESTRATOR_HOST])

        def launcher(child):
            run_dir = system.run_dir
            if not (run_dir / "network.json").exists():
                write_json_atomic(run_dir / "network.json", described)
                if profile is not None:
                    shutil.copy(profile, run_dir / "fastdds_profile.xml")
            return net.hosts[child.name].exec_prefix()

        system = SystemRun(args, launcher=launcher, addresses=setup.secure)
        if setup.cuts:
            scheduler = CutScheduler(net, system, setup.cuts, keep=[net.hosts["sim"].address])
            scheduler.start()
        signal.signal(signal.SIGTERM, previous)   # the run handles its own signals
        code = system.execute()
        signal.signal(signal.SIGTERM, on_term)
    except KeyboardInterrupt:
        code = 130
    except RuntimeError as exc:                  # a rogue that did not start, a network command that failed
        print(f"run_multihost: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        # no signal may cut the tear-down short
        handlers = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
        handlers[signal.SIGTERM] = previous
        try:
            if scheduler is not None:
                scheduler.stop()
            counts = {r.kind: rogues.stop(r) for r in started_rogues}
            run_dir = getattr(system, "run_dir", None)
            if run_dir is not None and (run_dir / "summary.json").exists():
                record_network(run_dir, described, net, setup, scheduler, counts)
        finally:
            net.close()
            shutil.rmtree(workdir, ignore_errors=True)
            for sig, handler in handlers.items():
                signal.signal(sig, handler)
            claim.release()
    exit_if_stuck(system, code)       # the network is gone: a teardown stuck in the middleware stops nothing more
    return code


def record_network(run_dir: Path, described: dict, net, setup: Setup, scheduler, rogue_counts: dict) -> None:
    """network.json and summary.json's ``network``: hosts, discovery, link faults, packet counts, rogues."""
    info = dict(described)
    info["drops"] = {host: {"probability": p, **linkfaults.input_counts(net, host)}
                     for host, p in setup.drops.items()}
    info["cuts"] = [{"host": c.host, "step": c.step, "steps": c.steps, "events": c.events} for c in setup.cuts]
    if rogue_counts:
        info["rogues"] = rogue_counts
    if scheduler is not None and scheduler.errors:
        info["errors"] = scheduler.errors
    write_json_atomic(run_dir / "network.json", info)
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["network"] = info
    write_json_atomic(run_dir / "summary.json", summary)


def main(argv=None) -> int:
    return run(argv)
