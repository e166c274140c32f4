"""``run_system.py``'s command line: the options, and the validated scenario they give (``configure``).

Exit codes: 0 run complete (also when a UAV node died: the run goes on without it, or respawned with
``--respawn``; the fault is in summary.json's ``faults``); 1 the sim or the base station died, or the
run stalled; 2 bad configuration or command line; 130 interrupted (SIGINT/SIGTERM; the summary is
marked incomplete). See ``supervision``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
from pathlib import Path

from uavtrack_core.controller_registry import BUILTIN_CONTROLLERS
from uavtrack_core.scenario import MODES, ScenarioError, load_scenario, with_overrides
from uavtrack_tools.bag.storage import StorageError, add_storage_arguments, storage_from_arguments
from uavtrack_tools.run.live import add_live_option
from uavtrack_tools.run.supervision import parse_kill

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="run_system.py",
        description="Run the uavtrack ROS 2 graph (sim, one UAV node per UAV, base station) on a scenario. "
                    "With no arguments: the paper's scenario, controller osa, lockstep, 900 steps.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--config", type=Path, default=None,
                   help="scenario params file (ROS 2 params-file format); its keys override the built-in "
                        "paper scenario (default: the built-in scenario only)")
    p.add_argument("--controller", default=None,
                   help=f"heading controller: {', '.join(BUILTIN_CONTROLLERS)}, package.module:Class, or an entry "
                        f"point of group uavtrack.controllers (default: the scenario's, osa)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random stream (default: the scenario's, 0)")
    p.add_argument("--steps", type=int, default=None, help="number of steps (default: the scenario's, 900)")
    p.add_argument("--uavs", type=int, default=None,
                   help="number of UAVs; other than the scenario's count, they start in the default formation: "
                        "evenly spaced on a 300 m circle about the base, heading counter-clockwise (N=2 is the paper's pair)")
    p.add_argument("--targets", type=int, default=None, metavar="M",
                   help="number of targets; other than the scenario's count, the extra ones start in the core's "
                        "default spread (with_targets); more than one makes it a many-targets graph")
    p.add_argument("--detection-probability", type=float, default=None, metavar="P",
                   help="measurement.detection_probability, in (0, 1] (default: the scenario's, 1)")
    p.add_argument("--clutter-rate", type=float, default=None, metavar="L",
                   help="measurement.clutter_rate: mean false echoes per UAV per step, >= 0 (default: the "
                        "scenario's, 0)")
    p.add_argument("--architecture", choices=("centralized", "decentralized"), default=None,
                   help="team.architecture: centralized (a base station fuses and steers) or decentralized (no "
                        "base: each UAV fuses its peers' measurements and picks its own heading; "
                        "docs/decentralized.md) (default: the scenario's, centralized)")
    p.add_argument("--links", choices=("full", "ring", "range"), default=None,
                   help="team.links of a decentralized team: who hears whom (default: the scenario's, full)")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="lockstep: simulated time, each step as soon as its loop has closed, deterministic; "
                        "realtime: wall-clock steps of dt/rate, nobody waits (default: the scenario's, lockstep)")
    p.add_argument("--rate", type=float, default=None,
                   help="realtime speed-up factor: a step lasts dt/rate wall seconds (default: the scenario's, 1)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID for the run, used as given (default: a free one in 1..100, claimed "
                        "on this machine so concurrent runs never share one)")
    p.add_argument("--uav-processes", type=int, default=None, metavar="K",
                   help="host the N UAV nodes in K processes (each UAV still its own node /uavN/uav): K = N is "
                        "one process per UAV (uavtrack-uav), K < N spreads them over K fleet processes "
                        "(uavtrack-fleet, one DDS participant each) (default: N for N <= 4, else one fleet "
                        "process per usable core, at least ceil(N / 32), at most N: the faster layout on "
                        "this machine)")
    p.add_argument("--discovery-range", choices=("LOCALHOST", "SUBNET", "SYSTEM_DEFAULT"), default=None,
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE for the run's nodes (default: LOCALHOST; SUBNET with "
                        "--secure, which refuses LOCALHOST: rmw_fastrtps then adds UDP and shared memory)")
    p.add_argument("--secure", action="store_true",
                   help="every node over TLS on TCPv4 only: a new CA and one certificate per process in "
                        "<run dir>/secure/keystore, each process's Fast DDS profile with its port plan "
                        "(see uavtrack_tools.secure)")
    p.add_argument("--keystore", type=Path, default=None, metavar="DIR",
                   help="use the certificates in DIR (from `uavtrack keystore create`) instead of new ones; "
                        "implies --secure")
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default: runs/<UTC time>_<controller>_seed<seed>/)")
    p.add_argument("--no-record", action="store_true", help="do not record the run's topics into <run dir>/bag/")
    add_storage_arguments(p, short=False)   # the bag's split limits and MCAP writer options, as bag record's
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    p.add_argument("--startup-timeout", type=float, default=60.0,
                   help="seconds to wait for the graph to become complete before step 1")
    p.add_argument("--stall-timeout", type=float, default=30.0,
                   help="seconds without a new estimate after which the run is declared stalled")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--respawn", action="store_true",
                   help="restart a UAV node that dies; it resumes from its last odometry the orchestrator saw "
                        "(resume_step/resume_x/resume_y/resume_heading) and rejoins the run; in lockstep the base waits "
                        "for it until it has caught up (at most half the stall timeout)")
    p.add_argument("--kill", action="append", default=[], metavar="NODE@STEP",
                   help="fault injection: the process of NODE (sim, base_station, uavK, fleetJ) SIGKILLs itself "
                        "when it is about to begin step STEP+1; repeatable (one per process)")
    add_live_option(p)
    p.add_argument("--wait-for-node", action="append", default=[], metavar="NODE",
                   help="hold the start until node NODE (another process's, such as a 'uavtrack live' started "
                        "before the run; see 'uavtrack node list') has subscribed to every topic of the graph, "
                        "so that it misses none of a short run's messages; repeatable")
    return p


def run_scenario(config=None, seed=None, steps=None, mode=None, rate=None, uavs=None, targets=None,
                 detection_probability=None, clutter_rate=None, controller=None, architecture=None, links=None):
    """The scenario of a run: the params file ``config`` (default: the paper's), the given values over it
    (None keeps the file's), validated together (ScenarioError naming a bad one). run_system's options and
    the bringup's launch arguments alike."""
    overrides = {key: value for key, value in (("seed", seed), ("steps", steps), ("system.mode", mode),
                                               ("system.rate", rate), ("team.architecture", architecture),
                                               ("team.links", links)) if value is not None}
    return with_overrides(load_scenario(config, **overrides), uavs, targets, detection_probability, clutter_rate,
                          controller)


def configure(args):
    """The validated scenario of the command line (raises ScenarioError)."""
    scenario = run_scenario(args.config, args.seed, args.steps, args.mode, args.rate, args.uavs, args.targets,
                            args.detection_probability, args.clutter_rate, args.controller,
                            getattr(args, "architecture", None), getattr(args, "links", None))
    if scenario.team.decentralized:
        refuse_for_team(scenario, args)
    if args.uav_processes is not None and not 1 <= args.uav_processes <= scenario.n_uavs:
        raise ScenarioError(f"--uav-processes must be in [1, N = {scenario.n_uavs}], got {args.uav_processes}",
                            "uav-processes")
    args.secure = args.secure or args.keystore is not None
    if args.secure and args.discovery_range == "LOCALHOST":
        raise ScenarioError("--secure cannot run with --discovery-range LOCALHOST: rmw_fastrtps then adds "
                            "shared-memory and UDP transports beside TLS (use SUBNET, the default with --secure)",
                            "discovery-range")
    if args.discovery_range is None:
        args.discovery_range = "SUBNET" if args.secure else "LOCALHOST"
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ScenarioError(f"--domain-id must be in [0, 232], got {args.domain_id}", "domain-id")
    for name in ("startup_timeout", "stall_timeout"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise ScenarioError(f"--{name.replace('_', '-')} must be positive, got {value}", name)
    try:
        args.kills = [parse_kill(spec, scenario.n_uavs, scenario.steps) for spec in args.kill]
    except ValueError as exc:
        raise ScenarioError(str(exc), "kill") from exc
    try:
        args.bag_storage = storage_from_arguments(args)
    except StorageError as exc:
        raise ScenarioError(str(exc), "bag storage") from exc
    return scenario


def refuse_for_team(scenario, args) -> None:
    """What a decentralized team's graph does not run (ScenarioError naming it): fleet processes (a member
    is a process of its own), the secure transport's port plan (made for the base's graph)."""
    if args.uav_processes is not None and args.uav_processes != scenario.n_uavs:
        raise ScenarioError(f"--uav-processes {args.uav_processes}: a decentralized team runs one process per UAV "
                            f"(N = {scenario.n_uavs})", "uav-processes")
    if args.secure or args.keystore is not None:
        raise ScenarioError("--secure runs the centralized graph only (its port plan is the base station's); "
                            "team.architecture is 'decentralized'", "secure")


def default_run_dir(scenario) -> Path:
    """runs/<UTC time>_<controller>_seed<seed>/"""
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{stamp}_{scenario.controller}_seed{scenario.seed}"
