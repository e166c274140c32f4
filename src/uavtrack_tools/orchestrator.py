"""``run_system``: start the whole graph, one process per node, run it, stop it, summarise it.

The launch package is not installable here; this is its replacement for uavtrack.
It validates the configuration before any process starts (exit 2 on bad input),
claims a ROS domain id of its own (localhost discovery unless told otherwise),
writes the effective scenario as a params file into the run directory, starts
``sim``, ``/uavN/uav`` and ``base_station``, watches them, records the run and
rebuilds it from the messages for the summary and plots.

Exit codes: 0 run complete (also when a UAV node died: the run goes on without it,
or respawned with ``--respawn``; the fault is in summary.json's ``faults``); 1 the sim
or the base station died, or the run stalled; 2 bad configuration or command line;
130 interrupted (SIGINT/SIGTERM; the summary is marked incomplete). See ``supervision``.
"""

from __future__ import annotations

from uavtrack_core.files import write_json_atomic

import argparse
import datetime as _dt
import math
import os
import signal
import sys
import time
from pathlib import Path

from uavtrack_core.scenario import (CONTROLLER_NAMES, MODES, ScenarioError, load_scenario, with_formation,
                                    write_params_file)

from .domains import PROFILE_VARIABLES, claim_domain_id, isolated_environment
from .layout import node_commands
from .live.launch import add_live_option, live_child, live_node_name, live_summary, port_taken, recorder_view
from .polling import EXECUTOR_PERIOD_S, POLL_PERIOD_S, handle_ready, polling_executor, take_messages
from .processes import Child, remove_orphan_segments, shm_snapshot, stop_all
from .supervision import FatalNodeDeath, arm_kills

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: at most this long catching up with every queued message before a node death is handled
DRAIN_TIMEOUT_S = 5.0
#: how often the run's recorder looks for topics beyond those it expects (the contract's and rcl's own are
#: subscribed before any node starts): a graph query every 0.1 s, over ~200 topics at N = 32, was 9% of
#: this process's samples (py-spy)
RECORDER_DISCOVERY_PERIOD_S = 1.0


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
                   help=f"heading controller: {', '.join(CONTROLLER_NAMES)}, package.module:Class, or an entry "
                        f"point of group uavtrack.controllers (default: the scenario's, osa)")
    p.add_argument("--seed", type=int, default=None, help="seed of every random stream (default: the scenario's, 0)")
    p.add_argument("--steps", type=int, default=None, help="number of steps (default: the scenario's, 900)")
    p.add_argument("--uavs", type=int, default=None,
                   help="number of UAVs; other than the scenario's count, they start in the default formation: "
                        "evenly spaced on a 300 m circle about the base, heading counter-clockwise (N=2 is the paper's pair)")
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
                        "(uavtrack-fleet, one DDS participant each) (default: N for N <= 4, else "
                        "ceil(N / 32))")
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


def configure(args):
    """The validated scenario of the command line (raises ScenarioError)."""
    overrides = {}
    for key, value in (("controller", args.controller), ("seed", args.seed), ("steps", args.steps),
                       ("system.mode", args.mode), ("system.rate", args.rate)):
        if value is not None:
            overrides[key] = value
    scenario = load_scenario(args.config, **overrides)
    if args.uavs is not None:
        if args.uavs < 1:
            raise ScenarioError(f"--uavs must be at least 1 (N >= 1), got {args.uavs}", "uavs")
        if args.uavs != scenario.n_uavs:
            scenario = with_formation(scenario, args.uavs)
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
    from .supervision import parse_kill
    try:
        args.kills = [parse_kill(spec, scenario.n_uavs, scenario.steps) for spec in args.kill]
    except ValueError as exc:
        raise ScenarioError(str(exc), "kill") from exc
    return scenario


def default_run_dir(scenario) -> Path:
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{stamp}_{scenario.controller}_seed{scenario.seed}"


class Progress:
    """A one-line progress bar on stderr (a line per 10% when stderr is not a terminal)."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.last_draw = 0.0

    def show(self, done: int, started: float) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        frac = done / self.total if self.total else 1.0
        if self.tty:
            if now - self.last_draw < 0.1 and done < self.total:
                return
            self.last_draw = now
            width = 30
            bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
            rate = done / max(now - started, 1e-9)
            sys.stderr.write(f"\r[{bar}] {done}/{self.total} steps  {rate:7.1f} steps/s")
            sys.stderr.flush()
        elif int(frac * 10) > self.last_decile:
            self.last_decile = int(frac * 10)
            sys.stderr.write(f"progress: {done}/{self.total} steps\n")

    def close(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")


class Interrupted(Exception):
    pass


class RunFailed(RuntimeError):
    """The run cannot go on (a fatal node death, a stall, a start-up timeout): exit 1."""

    def __init__(self, reason: str, node: str | None = None):
        super().__init__(reason)
        self.node = node


class SystemRun:
    """One run of the graph, in phases that read top to bottom:

    ``prepare`` (validate, claim a domain, write the params file) -> ``start`` (this process's node,
    recorder and monitor, then the children) -> ``supervise`` (one loop: the start gate, progress,
    node deaths, time-outs) -> ``finish`` (let the nodes exit) -> ``stop`` (children, bag, rclpy) ->
    ``report`` (summary.json, plots, the table). ``execute`` runs them and maps the outcome to an exit code.
    """

    def __init__(self, args, launcher=None):
        """``launcher``: child -> argv prefix that starts it (for example inside a network
        namespace: ``uavtrack_tools.multihost``); None starts each node directly."""
        self.args, self.launcher = args, launcher
        self.t_start = time.monotonic()
        # seconds since the command started (and when that was, Unix time, to line up with the nodes' logs)
        self.timings: dict[str, float] = {"started_s": 0.0, "started_unix_s": time.time()}
        self.outcome = {"complete": False, "reason": "", "failed_node": None}
        self.children: list[Child] = []
        self.live = None          # --live: the Foxglove server (in this process, or a Child), not a node of the graph
        self.node = self.executor = self.recorder = self.link_watch = None
        self.monitor = self.collector = self.faultlog = self.supervisor = None
        self.signals_received: list[str] = []
        self.executor_due = 0.0
        self.armed: dict = {}
        self.start_gate: Path | None = None

    def mark(self, name: str) -> float:
        self.timings[name] = time.monotonic() - self.t_start
        return self.timings[name]

    # ---------------------------------------------------------------- prepare
    def prepare(self) -> int | None:
        """Validate everything before anything starts; an exit code on bad input (nothing started)."""
        try:
            self.scenario = configure(self.args)
        except ScenarioError as exc:
            return self.usage_error(str(exc))
        if self.args.live is not None and (reason := port_taken(self.args.live)):
            return self.usage_error(reason)
        self.run_dir = self.args.out or default_run_dir(self.scenario)
        if self.run_dir.exists() and any(self.run_dir.iterdir()):
            return self.usage_error(f"run directory {self.run_dir} exists and is not empty")
        try:
            self.claim = claim_domain_id(self.args.domain_id)
        except RuntimeError as exc:
            return self.usage_error(str(exc))
        # the estimate's subscribers: the sim, the monitor's gate and the recorder, or with --live --no-record
        # the live process (it subscribes to every topic, the estimate among them: without it counted, the
        # base could start with the live process and the sim before this process's gate had opened)
        own_live = self.args.live is not None and self.args.no_record
        self.children = node_commands(self.scenario, self.run_dir / "params.yaml", self.run_dir,
                                      2 + (not self.args.no_record) + own_live, self.args.uav_processes)
        try:
            self.armed = arm_kills(self.children, getattr(self.args, "kills", []))
        except ValueError as exc:
            return self.usage_error(str(exc))
        self.secure = None
        if self.args.secure:
            from .secure.plan import SecureSetupError, plan_for_run
            try:
                self.secure = plan_for_run(self.run_dir, self.claim.domain_id, [c.name for c in self.children],
                                           self.args.keystore)
            except SecureSetupError as exc:
                return self.usage_error(str(exc))
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.params_file = write_params_file(self.scenario, self.run_dir / "params.yaml")
        self.env = isolated_environment(self.claim.domain_id)
        self.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = self.args.discovery_range
        if self.secure is not None:   # each process its own profile; this one's too (its recorder and monitor)
            self.secure.write()
            for child in self.children:
                child.extra.setdefault("env", {}).update(self.secure.env(child.name))
            self.env.update(self.secure.env("run_system"))
        os.environ.update({name: self.env[name] for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                             "OPENSSL_CONF", *PROFILE_VARIABLES) if name in self.env})
        self.progress = Progress(self.scenario.steps, enabled=not self.args.quiet)
        return None

    @staticmethod
    def usage_error(text: str) -> int:
        print(f"run_system: error: {text}", file=sys.stderr)
        return EXIT_USAGE

    # ---------------------------------------------------------------- start
    def start(self) -> None:
        """The children first, held at a start gate (``runtime.wait_for_start_gate``) while they import;
        this process's node, recorder and monitor (their subscriptions exist before any node's participant
        does, so nothing a node publishes is missed); then the gate opens. With --secure the other way
        round: the children in the port plan's stages, this process (a listener every other connects
        to) last (see ``secure.plan.start_stages``)."""
        if self.secure is None:
            self.start_children_at_gate()
        import rclpy  # after the environment is set: rclpy reads it at init
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from uavtrack_msgs_py import qos as ros_qos, topics as ros_topics

        from .faultlog import FaultLog
        from .monitor import RunCollector, RunMonitor
        from .supervision import Supervisor, UavListParameter

        sc, log = self.scenario, (lambda text: print(text, file=sys.stderr))
        self.collector = RunCollector(sc, sc.controller, sc.seed)
        self.faultlog = FaultLog(sc.n_uavs, sc.dt)
        self.supervisor = Supervisor(sc, self.faultlog, self.env, self.args.respawn, self.armed,
                                     log, run_dir=self.run_dir, catch_up_timeout=self.args.stall_timeout / 2)
        if self.secure is not None:
            from .secure.watch import DeadLinkWatch
            self.link_watch = DeadLinkWatch(self.secure, self.faultlog, log)
            self.start_children_in_stages(self.secure.start_stages())
            self.mark("children_started_s")
        rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = Node("run_system", parameter_overrides=[Parameter("use_sim_time", value=True)])
        if not self.args.no_record:
            from .bag import BagRecorder
            custom = {"uavtrack.scenario": self.params_file.read_text(),   # the bag alone suffices
                      "uavtrack.controller": sc.controller, "uavtrack.seed": str(sc.seed)}
            self.recorder = BagRecorder(self.node, self.run_dir / "bag", discovery_period=RECORDER_DISCOVERY_PERIOD_S,
                                        custom_data=custom)
            # the contract's topics are subscribed before any node starts: matching overlaps their start-up
            for name, type_name in ros_topics.all_topics(sc.n_uavs).items():
                self.recorder.expect(name, type_name, ros_qos.of_topic(name))
            for name, (type_name, offered) in ros_qos.ROS_TOPICS.items():
                self.recorder.expect(name, type_name, offered)
            if self.args.live is not None:        # served from the recorder's subscriptions
                self.live = recorder_view(self.args.live, self.recorder)
            self.recorder.start()
        self.monitor = RunMonitor(self.node, self.collector, self.recorder)
        self.monitor.absent = self.supervisor.absent      # one set: a UAV lost during start-up is not expected
        self.absent_parameter = UavListParameter(self.node, log, "absent_uavs")
        self.respawning_parameter = UavListParameter(self.node, log, "respawning_uavs")
        if self.args.respawn:
            self.respawning_parameter.connect()
        self.monitor.consume_reports(self.faultlog.on_report)
        self.executor = polling_executor()       # the subscriptions are taken by poll()
        self.executor.add_node(self.node)
        if self.args.live is not None:
            if self.live is None:                 # --no-record: no subscriptions to share, a process of its own
                self.live = live_child(self.run_dir, self.args.live)
                self.live.start(self.env)
            log(f"run_system: Foxglove live view on ws://localhost:{self.args.live}")
        if self.secure is None:
            self.open_start_gate()

    def start_children_at_gate(self) -> None:
        """Start every child held at the start gate: their imports (0.6 s of CPU each) overlap this
        process's set-up, on a machine whose other core would otherwise wait."""
        from uavtrack_msgs_py.runtime import START_AFTER_VARIABLE

        self.start_gate = self.run_dir / "logs" / ".start_gate"
        for child in self.children:
            child.extra.setdefault("env", {})[START_AFTER_VARIABLE] = str(self.start_gate)
            self.start_child(child)
        self.mark("children_started_s")

    def open_start_gate(self) -> None:
        """Let the children create their participants; a restarted child is not held (no gate)."""
        from uavtrack_msgs_py.runtime import START_AFTER_VARIABLE

        self.start_gate.touch()
        for child in self.children:
            child.extra["env"].pop(START_AFTER_VARIABLE, None)
        self.mark("start_gate_open_s")

    def start_child(self, child: Child) -> None:
        if self.launcher is not None:
            child.argv = [*self.launcher(child), *child.argv]
        child.start(self.env)

    def start_children_in_stages(self, stages: list[list[str]]) -> None:
        """Start every child at once, each stage after the first held back by a start gate (a file its
        process waits for before it creates its participant: ``runtime.wait_for_start_gate``), so their
        imports overlap; open the next stage's gate once each of this stage's processes has logged (its
        participant exists, its first connection attempts made) or exited, within the start-up timeout.
        Deaths are the supervisor's."""
        from uavtrack_msgs_py.runtime import START_AFTER_VARIABLE

        by_name = {child.name: child for child in self.children}
        gates = self.run_dir / "secure" / "start"
        gates.mkdir(parents=True, exist_ok=True)
        for k, stage in enumerate(stages):
            for name in stage:
                if k > 0:
                    by_name[name].extra.setdefault("env", {})[START_AFTER_VARIABLE] = str(gates / f"stage{k}")
                self.start_child(by_name[name])
        deadline = self.t_start + self.args.startup_timeout
        for k, stage in enumerate(stages):
            started = [by_name[name] for name in stage]
            while not all(c.has_logged() or not c.alive() for c in started) and time.monotonic() < deadline:
                if self.signals_received:
                    raise Interrupted(self.signals_received[0])
                time.sleep(POLL_PERIOD_S)
            if k + 1 < len(stages):
                (gates / f"stage{k + 1}").touch()

    def poll(self, period: float = POLL_PERIOD_S) -> None:
        """Take every queued message, run the timers and services every ``EXECUTOR_PERIOD_S``, sleep
        ``period``; Interrupted once a signal has come (see ``polling``)."""
        take_messages(self.node.subscriptions)
        now = time.monotonic()
        if now >= self.executor_due:
            self.executor_due = now + EXECUTOR_PERIOD_S
            handle_ready(self.executor, budget_s=0.01)
        if not self.signals_received:
            time.sleep(period)
        if self.signals_received:
            raise Interrupted(self.signals_received[0])

    def drain(self, timeout_s: float = DRAIN_TIMEOUT_S) -> None:
        """Take every queued message, unbudgeted, until none is left (at most ``timeout_s``): the view of
        the run is then current (the polls' budget lets it fall behind a fast loop on a loaded machine)."""
        deadline = time.monotonic() + timeout_s
        while take_messages(self.node.subscriptions, budget_s=max(0.0, deadline - time.monotonic())):
            if time.monotonic() >= deadline:
                break

    # ---------------------------------------------------------------- supervise
    def supervise(self) -> None:
        """Until the last estimate: open the start gate once the graph has matched, follow progress,
        handle node deaths (``Supervisor``), and give up on a start-up timeout or a stall (RunFailed)."""
        args, sc, monitor, supervisor = self.args, self.scenario, self.monitor, self.supervisor
        run_started, last_progress, last_done = None, time.monotonic(), -1
        graph_visible = gate_open = False
        while True:
            self.poll()
            if not graph_visible and not monitor.lacking_publishers():
                graph_visible = True                     # every publisher is visible from here
                self.mark("graph_visible_s")
            if graph_visible and not gate_open and not monitor.unmatched() and not self.awaited_nodes_not_subscribed():
                if self.secure is not None:              # nothing may run beside TLS (raises RunFailed)
                    self.check_secure_transport()
                monitor.open_gate()                      # every publisher has matched: let the base start
                gate_open = True
                self.mark("graph_matched_s")
            done = self.collector.steps_completed
            now = time.monotonic()
            if done != last_done:
                if done >= 0 and run_started is None:
                    run_started = now
                    self.mark("first_estimate_s")
                last_done, last_progress = done, now
                if done >= 0:
                    self.progress.show(done, run_started)
            if done >= sc.steps:
                self.outcome["complete"] = True
                self.mark("last_estimate_s")
                return
            if supervisor.new_deaths(self.children):  # what to do depends on where the run is: catch up
                self.drain()
                done = self.collector.steps_completed
            if self.link_watch is not None:              # a UAV process with a dead TCP link is stopped
                self.link_watch.check(self.children, done)
            try:
                supervisor.check(self.children, done, self.collector)
            except FatalNodeDeath as exc:
                raise RunFailed(str(exc), exc.node) from exc
            if supervisor.absent:
                self.absent_parameter.update(supervisor.absent)
            if args.respawn:
                supervisor.caught_up(self.collector, done)
                self.respawning_parameter.update(supervisor.respawning)
            if supervisor.base_dead is not None:
                sim = next(c for c in self.children if c.name == "sim")
                if not sim.alive():  # realtime: the sim went on to its end without the base
                    raise RunFailed(supervisor.base_dead + "; the sim finished without it (run incomplete)",
                                    "base_station")
                continue
            if done < 0 and now - self.t_start > args.startup_timeout:
                raise RunFailed(self.startup_timeout_reason())
            if done >= 0 and now - last_progress > args.stall_timeout:
                raise RunFailed(f"no new estimate for {args.stall_timeout:g} s after step {done}")

    def awaited_nodes_not_subscribed(self) -> list[str]:
        """The topics that a node the run waits for has not subscribed to yet, as ``NODE: TOPIC``: the
        ``uavtrack live`` process of --live --no-record, and each --wait-for-node. The run waits for them, as
        for this process's own subscriptions, so they miss no message (a node's transient-local history
        is gone once its process has exited)."""
        nodes = [live_node_name(self.live.pid)] if isinstance(self.live, Child) else []
        nodes += [name.lstrip("/") for name in self.args.wait_for_node]
        return [f"{node}: {topic}" for node in nodes for topic in self.monitor.not_subscribed_by(node)]

    def check_secure_transport(self) -> None:
        from .secure.verify import not_tcp_only
        problems = not_tcp_only({"run_system": os.getpid(), **{c.name: c.pid for c in self.children if c.alive()}})
        if problems:
            raise RunFailed("the secure transport is not the only one: " + "; ".join(problems)
                            + " (a Fast DDS profile it could not parse? see the node logs)")

    def startup_timeout_reason(self) -> str:
        lacking = self.monitor.lacking_publishers()
        unmatched = [] if lacking else self.monitor.unmatched()
        return (f"the graph did not become complete within {self.args.startup_timeout:g} s "
                f"(no publisher seen on: {', '.join(lacking) or 'none'}"
                + (f"; not yet matched: {', '.join(unmatched)}" if unmatched else "")
                + (f"; not yet subscribed by the nodes the run waits for: {', '.join(live)}"
                   if not lacking and not unmatched and (live := self.awaited_nodes_not_subscribed()) else "")
                + f"; the base waits for every UAV's initial odometry); see {self.run_dir / 'logs'}")

    def finish(self) -> None:
        """Let the nodes exit on their own after the last step (3 s at most; stragglers are stopped)."""
        deadline = time.monotonic() + 3.0
        while any(c.alive() for c in self.children) and time.monotonic() < deadline:
            self.poll()

    # ---------------------------------------------------------------- stop and report
    def stop(self) -> None:
        """Every child stopped, the bag finished, rclpy shut down, orphaned shared memory removed."""
        import rclpy

        stop_all(self.children + ([self.live] if isinstance(self.live, Child) else []))
        self.mark("nodes_stopped_s")
        if self.start_gate is not None:
            self.start_gate.unlink(missing_ok=True)
        self.bag_summary = None
        if self.recorder is not None and self.recorder.writer is not None:
            try:
                self.bag_summary = self.recorder.stop()
            except Exception as exc:  # keep going: the summary must still be written
                print(f"run_system: warning: finishing the bag failed: {exc}", file=sys.stderr)
        if self.live is not None and not isinstance(self.live, Child):
            self.live.close()
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=1.0)   # releases the node's handles its wait generator holds
        if self.node is not None:
            self.node.destroy_node()
        rclpy.try_shutdown()
        self.removed = remove_orphan_segments(self.shm_before)
        self.claim.release()
        self.mark("bag_closed_s")

    def report(self, code: int) -> None:
        """summary.json, the plots, the table; the error line for a failed run."""
        summary = summarise(self.scenario, self.collector, self.outcome, time.monotonic() - self.t_start,
                            self.children, self.claim.domain_id, self.run_dir, self.recorder is not None,
                            self.removed, self.bag_summary)
        if self.faultlog is not None:
            summary.update(self.faultlog.summary())
            for child in self.children:
                if child.extra.get("previous"):
                    summary["nodes"][child.name]["previous_processes"] = child.extra["previous"]
                    summary["nodes"][child.name]["restarts"] = child.restarts
        if self.collector is not None and self.collector.steps_completed >= 1 and not self.args.no_plots:
            try:
                from uavtrack_core.plots import plot_run
                summary["plots"] = [str(p.relative_to(self.run_dir)) for p in plot_run(self.collector.run(),
                                                                                       self.run_dir)]
            except Exception as exc:
                print(f"run_system: warning: plotting failed: {exc}", file=sys.stderr)
        self.mark("plots_done_s")
        if self.live is not None:
            summary["live"] = live_summary(self.live, self.args.live)
        summary["timings"] = self.timings
        summary["transport"] = self.secure.summary() if self.secure is not None else {"transport": "default"}
        write_json_atomic(self.run_dir / "summary.json", summary)
        print_summary(summary, self.run_dir)
        if code == EXIT_FAILED:
            print(f"run_system: error: {self.outcome['reason']}", file=sys.stderr)

    # ---------------------------------------------------------------- all of it
    def execute(self) -> int:
        code = self.prepare()
        if code is not None:
            return code

        # the handler only records the signal: an exception raised inside an rclpy call (the handler runs
        # wherever the main thread is) comes out as a pybind11 cast error instead of Interrupted
        def on_signal(signum, _frame):
            self.signals_received.append(signal.Signals(signum).name)

        old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.shm_before = shm_snapshot()
        try:
            self.start()
            self.supervise()
            if not self.args.no_plots:       # while the nodes exit and the bag is finished
                from uavtrack_core.plots import preload_in_background
                preload_in_background()
            self.finish()
            code = EXIT_OK
        except Interrupted as exc:
            self.outcome["reason"] = f"interrupted by {exc}"
            code = EXIT_INTERRUPTED
        except RunFailed as exc:
            self.outcome.update(reason=str(exc), failed_node=exc.node)
            code = EXIT_FAILED
        except RuntimeError as exc:    # anything else that stops the run (rclpy, the recorder): exit 1 too
            self.outcome["reason"] = f"{type(exc).__name__}: {exc}"
            code = EXIT_FAILED
        finally:
            self.progress.close()
            # from here on, a second Ctrl-C must not cut the clean-up short
            for sig in old_handlers:
                signal.signal(sig, signal.SIG_IGN)
            try:
                self.stop()
            finally:
                for sig, handler in old_handlers.items():
                    signal.signal(sig, handler)
        self.report(code)
        return code


def run(args) -> int:
    return SystemRun(args).execute()


def run_figures(scenario, collector) -> dict:
    """The figures of a run rebuilt from its messages (live or from a bag): core metrics plus the
    base's counters. ``uavtrack bag analyze`` calls this too, so both give the same numbers."""
    import numpy as np

    from uavtrack_core.metrics import run_summary

    steps_completed = max(collector.steps_completed, 0)
    figures = {"steps_completed": steps_completed, "position_rmse": None, "final_position_error": None,
               "nees_mean": None, "pcrlb_mean": None}
    if steps_completed < 1:
        return figures
    core = run_summary(collector.run(steps_completed), scenario)
    for key in ("position_rmse", "final_position_error", "nees_mean", "pcrlb_mean", "diverged"):
        figures[key] = core[key]
    values = collector.last_filter_values
    figures["missing_measurements"] = int(values.get("missing_total", 0))
    figures["late_measurements"] = int(values.get("late_total", 0))
    latency = collector.latency_ms[1:steps_completed + 1]
    latency = latency[latency > 0]
    if latency.size:
        figures["measurement_to_command_ms_p50"] = float(np.percentile(latency, 50))
        figures["measurement_to_command_ms_p99"] = float(np.percentile(latency, 99))
    figures["stale_uavs"] = {f"uav{i + 1}": k for i, k in sorted(collector.stale_seen.items())}
    return figures


def summarise(scenario, collector, outcome, wall, children, domain_id, run_dir, recorded, removed, bag_summary):
    """summary.json: the run's figures and how it ended."""
    steps_completed = max(collector.steps_completed, 0) if collector is not None else 0
    summary = {
        "complete": bool(outcome["complete"]),
        "reason": outcome["reason"],
        "steps": scenario.steps,
        "steps_completed": steps_completed,
        "controller": scenario.controller,
        "seed": scenario.seed,
        "uavs": scenario.n_uavs,
        "mode": scenario.mode,
        "rate": scenario.rate,
        "dt": scenario.dt,
        "domain_id": domain_id,
        "position_rmse": None,
        "final_position_error": None,
        "nees_mean": None,
        "pcrlb_mean": None,
        "wall_s": wall,
        "real_time_factor": steps_completed * scenario.dt / wall if wall > 0 else None,
        "nodes": {c.name: {"pid": c.pid, "exit_code": c.poll(), "killed": c.killed} for c in children},
        "uav_processes": {c.name: [f"uav{i + 1}" for i in c.extra["uavs"]] for c in children if c.extra.get("uavs")},
        "failed_node": outcome["failed_node"],
        "removed_shm_segments": removed,
        "params_file": "params.yaml",
        "logs": "logs/",
        "bag": "bag/" if recorded else None,
    }
    if collector is not None:
        summary.update(run_figures(scenario, collector))
    if bag_summary is not None:
        summary["bag_message_counts"] = {t.name: t.message_count for t in bag_summary.topics}
    return summary


def print_summary(summary: dict, run_dir: Path) -> None:
    def fmt(value, unit="", digits=2):
        if value is None:
            return "-"
        if isinstance(value, float):
            return f"{value:.{digits}f}{unit}"
        return f"{value}{unit}"

    rows = [
        ("complete", "yes" if summary["complete"] else f"no ({summary['reason']})"),
        ("controller / seed / UAVs", f"{summary['controller']} / {summary['seed']} / {summary['uavs']}"),
        ("mode", summary["mode"] + (f" x{summary['rate']:g}" if summary["mode"] == "realtime" else "")),
        ("steps completed", f"{summary['steps_completed']} of {summary['steps']}"),
        ("position RMSE", fmt(summary["position_rmse"], " m")),
        ("final position error", fmt(summary["final_position_error"], " m")),
        ("mean NEES (4 dof)", fmt(summary["nees_mean"])),
        ("PCRLB (time-avg)", fmt(summary["pcrlb_mean"], " m")),
        ("wall time", fmt(summary["wall_s"], " s")),
        ("real-time factor", fmt(summary["real_time_factor"], "x", 1)),
    ]
    if summary["mode"] == "realtime" and "missing_measurements" in summary:
        rows.append(("missing / late measurements",
                     f"{summary['missing_measurements']} / {summary['late_measurements']}"))
    if summary.get("fault_counts"):
        rows.append(("faults", ", ".join(f"{n} {kind}" for kind, n in summary["fault_counts"].items())))
        died = [f"{f['node']} {'during start-up' if f.get('during_startup') else 'after step ' + str(f['step'])} "
                f"(exit {f.get('exit_code')}): {f['action']}"
                for f in summary.get("faults", []) if f["kind"] == "node_died"]
        for line in died:
            rows.append(("node died", line))
    width = max(len(k) for k, _ in rows)
    print(f"uavtrack run: {run_dir}")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
