"""``run_system``: start the whole graph, one process per node, run it, stop it, summarise it.

The launch package is not installable here; this is its replacement for uavtrack. A run is a
sequence of phases (``SystemRun``): ``prepare`` validates everything before any process starts (exit 2
on bad input), claims a ROS domain id of its own (localhost discovery unless told otherwise) and
writes the effective scenario as a params file into the run directory; ``start`` starts ``sim``,
``/uavN/uav`` and ``base_station`` (managed nodes, unconfigured) and this process's recorder and
monitor; ``supervise`` brings the nodes up as their lifecycle manager (``lifecycle``) and follows the
run to its last estimate; ``finish`` shuts them down through their transitions and ``stop`` cleans
up; ``report`` rebuilds the run from its messages for summary.json and the plots. Exit codes:
``options``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from uavtrack_core.files import write_json_atomic
from uavtrack_core.progress import Progress
from uavtrack_core.scenario import ScenarioError, write_params_file
from uavtrack_tools.ros.domains import PROFILE_VARIABLES, DomainClaim, claim_domain_id, isolated_environment
from uavtrack_tools.run.failures import Interrupted, RunFailed
from uavtrack_tools.run.layout import node_commands
from uavtrack_tools.run.lifecycle import LifecycleManager, StartUp, managed_nodes, shut_down
from uavtrack_tools.run.live import live_child, live_node_name, live_summary, port_taken, recorder_view
from uavtrack_tools.run.observer import Observer, finish_recorder, open_node, run_recorder, within
from uavtrack_tools.run.options import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    build_parser,
    configure,
    default_run_dir,
)
from uavtrack_tools.run.processes import Child, remove_orphan_segments, shm_snapshot, stop_all
from uavtrack_tools.run.startup import ChildStarter
from uavtrack_tools.run.summary import Outcome, RunRecord, print_summary, summarise
from uavtrack_tools.run.supervision import FatalNodeDeath, arm_kills


@dataclass
class RunPlan:
    """What ``prepare`` validated and wrote: the scenario, where the run goes, its domain, its children
    (not started), the ``--kill`` faults armed in them, the secure branch if any, the run's environment."""

    scenario: object
    run_dir: Path
    claim: DomainClaim
    children: list[Child]
    armed: dict
    secure: object | None
    params_file: Path
    env: dict


@dataclass
class RunWatch:
    """What ``start`` creates in this process to follow the run: the collector, the fault log and the
    supervisor first, then (once rclpy is up) the node's observer, the recorder, the monitor, the
    base's UAV-list parameters and the lifecycle manager with its start-up sequence."""

    collector: object
    faultlog: object
    supervisor: object
    observer: Observer | None = None
    recorder: object | None = None
    monitor: object | None = None
    absent_parameter: object | None = None
    respawning_parameter: object | None = None
    lifecycle: LifecycleManager | None = None
    startup: StartUp | None = None


#: seconds the middleware's teardown at the end (the recorder's subscriptions, the node, rclpy) may take
TEARDOWN_TIMEOUT_S = 15.0

#: seconds each end-of-run lifecycle transition may take (a finished node first waits up to 2 s for its
#: readers' acknowledgements: ``uavtrack_msgs_py.runtime.FINISHED_ACK_TIMEOUT_S``)
FINISH_TRANSITION_TIMEOUT_S = 5.0


def plot_of(scenario, collector, run_dir) -> list:
    """The run's plots: the single target's trajectory and error, or many targets' tracks and GOSPA."""
    import numpy as np

    from uavtrack_core import plots

    if getattr(collector, "team", False):
        return plots.plot_team_run(collector.view(), run_dir)
    if not scenario.multi_target:
        return plots.plot_run(collector.run(), run_dir)
    from uavtrack_tools.run.monitor import multi_run

    steps = collector.steps_completed
    run = multi_run(collector, steps, [np.zeros((0, 4))] * (steps + 1))
    return plots.plot_multi_run(run, run_dir, uav_positions=collector.run().uav_positions[:steps + 1],
                                cutoff=scenario.targets.ospa_cutoff, order=scenario.targets.ospa_order)


class SystemRun:
    """One run of the graph: ``prepare`` -> ``start`` -> ``supervise`` -> ``finish`` -> ``stop`` ->
    ``report``; ``execute`` runs them and maps the outcome to an exit code."""

    def __init__(self, args, launcher=None, addresses: dict[str, str] | None = None):
        """``launcher``: child -> argv prefix that starts it (for example inside a network namespace:
        ``net.multihost``); None starts each node directly. ``addresses``: each process's host address
        (``run_system`` for this one) when each is on a host of its own: the secure port plan's."""
        self.args, self.launcher, self.addresses = args, launcher, addresses
        self.t_start = time.monotonic()
        # seconds since the command started (and when that was, Unix time, to line up with the nodes' logs)
        self.timings: dict[str, float] = {"started_s": 0.0, "started_unix_s": time.time()}
        self.outcome = Outcome()
        self.signals: list[str] = []          # signals received (the handler only records them)
        self.plan: RunPlan | None = None
        self.watch: RunWatch | None = None
        self.progress = Progress(0, enabled=False)   # the steps' bar, from the first estimate on
        self.live = None          # --live: the Foxglove server (in this process, or a Child), not a node of the graph
        self.shm_before: set = set()
        self.teardown_hung = False     # the middleware's teardown never returned (``stop``)
        self.removed: list[str] = []
        self.bag_summary = None

    def mark(self, name: str) -> float:
        self.timings[name] = time.monotonic() - self.t_start
        return self.timings[name]

    @property
    def children(self) -> list[Child]:
        return self.plan.children if self.plan is not None else []

    @property
    def run_dir(self) -> Path | None:
        return self.plan.run_dir if self.plan is not None else None

    @property
    def collector(self):
        """The run rebuilt from its messages so far (None before ``start``)."""
        return self.watch.collector if self.watch is not None else None

    # ---------------------------------------------------------------- prepare
    def prepare(self) -> int | None:
        """Validate everything before anything starts; an exit code on bad input (nothing started)."""
        try:
            scenario = configure(self.args)
        except ScenarioError as exc:
            return usage_error(str(exc))
        if self.args.live is not None and (reason := port_taken(self.args.live)):
            return usage_error(reason)
        run_dir = self.args.out or default_run_dir(scenario)
        if run_dir.exists() and any(run_dir.iterdir()):
            return usage_error(f"run directory {run_dir} exists and is not empty")
        try:
            claim = claim_domain_id(self.args.domain_id)
        except RuntimeError as exc:
            return usage_error(str(exc))
        try:
            self.plan = self.plan_children(scenario, run_dir, claim)
        except (ValueError, RuntimeError) as exc:    # a --kill that names no process, a bad keystore or port
            claim.release()
            return usage_error(str(exc))
        self.write_plan()
        return None

    def plan_children(self, scenario, run_dir: Path, claim: DomainClaim) -> RunPlan:
        """The children, their --kill faults and the secure branch; ValueError on a bad one."""
        # the estimate's subscribers: the sim, the monitor's gate and the recorder, or with --live --no-record
        # the live process (it subscribes to every topic, the estimate among them: without it counted, the
        # base could start with the live process and the sim before this process's gate had opened)
        own_live = self.args.live is not None and self.args.no_record
        checkpoint = run_dir / "checkpoint" if self.args.respawn else None
        children = node_commands(scenario, run_dir / "params.yaml", run_dir,
                                 2 + (not self.args.no_record) + own_live, self.args.uav_processes, checkpoint)
        armed = arm_kills(children, getattr(self.args, "kills", []))
        secure = None
        if self.args.secure:
            from uavtrack_tools.run.secure import SecureBranch
            secure = SecureBranch.plan_run(run_dir, claim.domain_id, children, self.args.keystore, self.addresses)
        return RunPlan(scenario, run_dir, claim, children, armed, secure, run_dir / "params.yaml", {})

    def write_plan(self) -> None:
        """The run directory, its params file, the run's environment (this process's too: rclpy reads it
        at init) and, with --secure, the keystore and every process's profile."""
        plan = self.plan
        plan.run_dir.mkdir(parents=True, exist_ok=True)
        write_params_file(plan.scenario, plan.params_file)
        plan.env = isolated_environment(plan.claim.domain_id)
        plan.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = self.args.discovery_range
        if plan.secure is not None:
            plan.secure.write(plan.children, plan.env)
        os.environ.update({name: plan.env[name] for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                             "OPENSSL_CONF", *PROFILE_VARIABLES) if name in plan.env})

    # ---------------------------------------------------------------- start
    def start(self) -> None:
        """The children first: their nodes come up unconfigured and publish nothing until activated, so
        they start at once and their imports overlap this process's set-up; then this process's node,
        recorder, monitor and lifecycle manager. With --secure the children start in the port plan's
        stages, this process (a listener every other connects to) last."""
        from uavtrack_tools.run.faultlog import FaultLog
        from uavtrack_tools.run.monitor import RunCollector, RunMonitor
        from uavtrack_tools.run.supervision import Supervisor, UavListParameter

        plan, sc, log = self.plan, self.plan.scenario, (lambda text: print(text, file=sys.stderr))
        starter = ChildStarter(plan.env, self.launcher)
        if plan.secure is None:
            for child in plan.children:
                starter.start(child)
            self.mark("children_started_s")
        supervisor = Supervisor(sc, FaultLog(sc.n_uavs, sc.dt), plan.env, self.args.respawn, plan.armed, log,
                                run_dir=plan.run_dir, catch_up_timeout=self.args.stall_timeout / 2)
        if sc.team.decentralized:
            from uavtrack_tools.run.team import TeamCollector
            collector = TeamCollector(sc, sc.controller, sc.seed)
        else:
            collector = RunCollector(sc, sc.controller, sc.seed)
        watch = self.watch = RunWatch(collector, supervisor.faultlog, supervisor)
        if plan.secure is not None:
            plan.secure.start(starter, plan.children, plan.run_dir, self.t_start + self.args.startup_timeout,
                              self.check_signals, watch.faultlog, log)
            self.mark("children_started_s")
        node = open_node()
        watch.observer = Observer(node, self.signals)
        if not self.args.no_record:
            watch.recorder = run_recorder(node, sc, plan.run_dir, plan.params_file, self.args.bag_storage,
                                          [name for child in plan.children for name in managed_nodes(child)])
            if self.args.live is not None:        # served from the recorder's subscriptions
                self.live = recorder_view(self.args.live, watch.recorder)
            watch.recorder.start()
        watch.monitor = RunMonitor(node, watch.collector, watch.recorder)
        watch.monitor.absent = supervisor.absent      # one set: a UAV lost during start-up is not expected
        if not sc.team.decentralized:       # the base's parameters (a team has no base)
            watch.absent_parameter = UavListParameter(node, log, "absent_uavs")
            watch.respawning_parameter = UavListParameter(node, log, "respawning_uavs")
            if self.args.respawn:
                watch.respawning_parameter.connect()
        watch.monitor.consume_reports(watch.faultlog.on_report)
        watch.lifecycle = LifecycleManager(node, plan.children)
        watch.startup = StartUp(watch.lifecycle)
        if self.args.live is not None:
            if self.live is None:                 # --no-record: no subscriptions to share, a process of its own
                self.live = live_child(plan.run_dir, self.args.live)
                self.live.start(plan.env)
            log(f"run_system: Foxglove live view on ws://localhost:{self.args.live}")

    def check_signals(self) -> None:
        if self.signals:
            raise Interrupted(self.signals[0])

    # ---------------------------------------------------------------- supervise
    def supervise(self) -> None:
        """Until the last estimate: open the start gate once the graph has matched, follow progress,
        handle node deaths (``Supervisor``), and give up on a start-up timeout or a stall (RunFailed)."""
        args, sc, watch = self.args, self.plan.scenario, self.watch
        run_started, last_progress, last_done = None, time.monotonic(), -1
        while True:
            watch.observer.poll(urgent=not watch.startup.running)   # lifecycle answers at once
            self.follow_start_up()
            done = watch.collector.steps_completed
            now = time.monotonic()
            if done != last_done:
                if done >= 0 and run_started is None:
                    run_started = now
                    self.mark("first_estimate_s")
                    self.progress = Progress(sc.steps, "steps", enabled=not args.quiet)
                last_done, last_progress = done, now
                if done >= 0:
                    self.progress.update(done)
            if done >= sc.steps:
                watch.supervisor.base_recovered(done)     # an outage the run went past before it was looked at
                self.outcome.complete = True
                self.mark("last_estimate_s")
                return
            if self.handle_faults() is None:     # the base is dead and the sim goes on: wait for either
                continue
            if done < 0 and now - self.t_start > args.startup_timeout:
                raise RunFailed(self.startup_timeout_reason())
            if done >= 0 and now - last_progress > args.stall_timeout:
                raise RunFailed(f"no new estimate for {args.stall_timeout:g} s after step {done}")

    def follow_start_up(self) -> None:
        """Advance the lifecycle start-up (``lifecycle.StartUp``): configure, wait until every publisher
        has matched (and the nodes the run waits for have subscribed), check the secure transport and
        open the monitor's estimate subscription, activate group by group."""
        if not self.watch.startup.running:
            self.watch.startup.advance(self.graph_ready, self.on_graph_matched, self.mark)

    def graph_ready(self) -> bool:
        monitor = self.watch.monitor
        if monitor.lacking_publishers():
            return False
        if "graph_visible_s" not in self.timings:
            self.mark("graph_visible_s")                 # every publisher is visible from here
        return not monitor.unmatched() and not self.awaited_nodes_not_subscribed()

    def on_graph_matched(self) -> None:
        if self.plan.secure is not None:                 # nothing may run beside TLS (raises RunFailed)
            self.plan.secure.check_transport(self.children)
        self.watch.monitor.open_gate()                   # the base counts this subscriber before step 0
        self.mark("graph_matched_s")

    def handle_faults(self) -> int | None:
        """Node deaths, dead links and respawns handled; the steps completed, or None while the base is
        dead and the sim still runs (realtime: it goes on to its end without the base)."""
        watch, supervisor = self.watch, self.watch.supervisor
        if supervisor.new_deaths(self.children):  # what to do depends on where the run is: catch up
            watch.observer.drain()
        done = watch.collector.steps_completed
        if self.plan.secure is not None:              # a UAV process with a dead TCP link is stopped
            self.plan.secure.check_links(self.children, done)
        try:
            supervisor.check(self.children, done, watch.collector)
        except FatalNodeDeath as exc:
            raise RunFailed(str(exc), exc.node) from exc
        if supervisor.absent and watch.startup.configured and watch.absent_parameter is not None:
            watch.absent_parameter.update(supervisor.absent)     # declared once the base is configured
        if supervisor.outages or supervisor.sim_outages:
            supervisor.base_recovered(done)
        if self.args.respawn and watch.respawning_parameter is not None:
            supervisor.caught_up(watch.collector, done)
            watch.respawning_parameter.update(supervisor.respawning)
        if supervisor.base_dead is not None:
            sim = next(c for c in self.children if c.name == "sim")
            if not sim.alive():
                raise RunFailed(supervisor.base_dead + "; the sim finished without it (run incomplete)",
                                "base_station")
            return None
        return done

    def awaited_nodes_not_subscribed(self) -> list[str]:
        """The topics that a node the run waits for has not subscribed to yet, as ``NODE: TOPIC``: the
        ``uavtrack live`` process of --live --no-record, and each --wait-for-node. The run waits for them, as
        for this process's own subscriptions, so they miss no message (a node's transient-local history
        is gone once its process has exited)."""
        nodes = [live_node_name(self.live.pid)] if isinstance(self.live, Child) else []
        nodes += [name.lstrip("/") for name in self.args.wait_for_node]
        return [f"{node}: {topic}" for node in nodes for topic in self.watch.monitor.not_subscribed_by(node)]

    def startup_timeout_reason(self) -> str:
        startup = self.watch.startup
        if startup.phase in ("services", "configuring", "activating"):
            return (f"the graph did not come up within {self.args.startup_timeout:g} s ({startup.waiting_for()}); "
                    f"see {self.plan.run_dir / 'logs'}")
        monitor = self.watch.monitor
        lacking = monitor.lacking_publishers()
        unmatched = [] if lacking else monitor.unmatched()
        awaited = [] if lacking or unmatched else self.awaited_nodes_not_subscribed()
        return (f"the graph did not become complete within {self.args.startup_timeout:g} s "
                f"(no publisher seen on: {', '.join(lacking) or 'none'}"
                + (f"; not yet matched: {', '.join(unmatched)}" if unmatched else "")
                + (f"; not yet subscribed by the nodes the run waits for: {', '.join(awaited)}" if awaited else "")
                + f"; the base waits for every UAV's initial odometry); see {self.plan.run_dir / 'logs'}")

    def finish(self) -> None:
        """Shut every managed node down through deactivate, cleanup and shutdown (``lifecycle.shut_down``),
        then let the processes exit (3 s at most; stragglers are stopped)."""
        shut_down(self.watch.lifecycle, lambda: self.watch.observer.poll(urgent=True), FINISH_TRANSITION_TIMEOUT_S,
                  lambda text: print(text, file=sys.stderr))
        self.mark("nodes_shut_down_s")
        deadline = time.monotonic() + 3.0
        while any(c.alive() for c in self.children) and time.monotonic() < deadline:
            self.watch.observer.poll()

    # ---------------------------------------------------------------- stop and report
    def stop(self) -> None:
        """Every child stopped, the bag finished, rclpy shut down, orphaned shared memory removed."""
        import rclpy

        stop_all(self.children + ([self.live] if isinstance(self.live, Child) else []))
        self.mark("nodes_stopped_s")
        if self.watch is not None:
            self.bag_summary = finish_recorder(self.watch.recorder)

        def teardown():
            if self.watch is not None and self.watch.recorder is not None:
                self.watch.recorder.stop()
            if self.live is not None and not isinstance(self.live, Child):
                self.live.close()
            if self.watch is not None and self.watch.observer is not None:
                self.watch.observer.close()
            rclpy.try_shutdown()

        # a dead process can leave a Fast DDS shared-memory port locked, and destroying an endpoint then
        # blocks for good on its mutex (seen: Subscription.destroy -> SharedMemManager::Port::regenerate_port):
        # the bag is finished already; the summary is written and the process exits without the teardown
        if not within(TEARDOWN_TIMEOUT_S, teardown):
            self.teardown_hung = True
            print(f"run_system: warning: the middleware's teardown did not return within {TEARDOWN_TIMEOUT_S:g} s "
                  "(a shared-memory port left locked by a dead process); the run's files are complete, exiting "
                  "without it", file=sys.stderr)
        self.removed = remove_orphan_segments(self.shm_before)
        self.plan.claim.release()
        self.mark("bag_closed_s")

    def report(self, code: int) -> None:
        """summary.json, the plots, the table; the error line for a failed run."""
        plan, watch = self.plan, self.watch
        summary = summarise(RunRecord(plan.scenario, self.outcome, time.monotonic() - self.t_start, plan.children,
                                      plan.claim.domain_id, plan.run_dir, watch.collector if watch else None,
                                      watch is not None and watch.recorder is not None, self.removed, self.bag_summary))
        if watch is not None:
            summary.update(watch.faultlog.summary())
            if watch.lifecycle is not None:
                summary["lifecycle"] = watch.lifecycle.summary()
            if watch.supervisor.outages:
                summary["base_outages"] = watch.supervisor.outage_summary(watch.collector)
            if watch.supervisor.sim_outages:
                summary["sim_outages"] = watch.supervisor.outage_summary(watch.collector, watch.supervisor.sim_outages)
        if watch is not None and watch.collector.steps_completed >= 1 and not self.args.no_plots:
            try:
                summary["plots"] = [str(p.relative_to(plan.run_dir)) for p in plot_of(plan.scenario, watch.collector,
                                                                                      plan.run_dir)]
            except Exception as exc:
                print(f"run_system: warning: plotting failed: {exc}", file=sys.stderr)
        self.mark("plots_done_s")
        if self.live is not None:
            summary["live"] = live_summary(self.live, self.args.live)
        summary["timings"] = self.timings
        summary["transport"] = plan.secure.summary() if plan.secure is not None else {"transport": "default"}
        if (stopped := self.recording_stopped()) is not None:
            summary["recording_stopped"] = stopped
        try:
            write_json_atomic(plan.run_dir / "summary.json", summary)
        except OSError as exc:          # a full disk: the summary goes to stdout instead
            print(f"run_system: error: cannot write {plan.run_dir / 'summary.json'} ({exc.strerror}); "
                  f"the summary:\n{json.dumps(summary, indent=1, default=str)}", file=sys.stderr)
        print_summary(summary, plan.run_dir)
        if code == EXIT_FAILED:
            print(f"run_system: error: {self.outcome.reason}", file=sys.stderr)

    def recording_stopped(self) -> str | None:
        """Why the recorder stopped before the run's end (``no space left on device``), or None."""
        recorder = self.watch.recorder if self.watch is not None else None
        writer = getattr(recorder, "writer", None)
        return None if writer is None or writer.stopped is None else writer.stopped

    # ---------------------------------------------------------------- all of it
    def execute(self) -> int:
        code = self.prepare()
        if code is not None:
            return code

        # the handler only records the signal: an exception raised inside an rclpy call (the handler runs
        # wherever the main thread is) comes out as a pybind11 cast error instead of Interrupted
        def on_signal(signum, _frame):
            self.signals.append(signal.Signals(signum).name)

        # SIGHUP (its terminal closed) stops the run as SIGTERM does
        old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        self.shm_before = shm_snapshot()
        try:
            code = self.run_phases()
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
        if code == EXIT_OK and (stopped := self.recording_stopped()) is not None:
            code, self.outcome.reason = EXIT_FAILED, f"recording stopped: {stopped}"   # tracking went on to the end
        self.report(code)
        return code

    def run_phases(self) -> int:
        """start, supervise, finish: the exit code of how they ended."""
        try:
            self.start()
            self.supervise()
            if not self.args.no_plots:       # while the nodes exit and the bag is finished
                from uavtrack_core.plots import preload_in_background
                preload_in_background()
            self.finish()
            return EXIT_OK
        except Interrupted as exc:
            self.outcome.reason = f"interrupted by {exc}"
            return EXIT_INTERRUPTED
        except RunFailed as exc:
            self.outcome.reason, self.outcome.failed_node = str(exc), exc.node
            return EXIT_FAILED
        except RuntimeError as exc:    # anything else that stops the run (rclpy, the recorder): exit 1 too
            self.outcome.reason = f"{type(exc).__name__}: {exc}"
            return EXIT_FAILED


def usage_error(text: str) -> int:
    print(f"run_system: error: {text}", file=sys.stderr)
    return EXIT_USAGE


def exit_if_stuck(run, code: int) -> None:
    """Exit at once with ``code`` if ``run``'s teardown left a thread stuck in the middleware (``stop``):
    the interpreter's own exit would wait on it, or on rclpy's finalisers behind the same lock."""
    if run is not None and getattr(run, "teardown_hung", False):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def main(argv=None) -> int:
    run = SystemRun(build_parser().parse_args(argv))
    code = run.execute()
    exit_if_stuck(run, code)
    return code


if __name__ == "__main__":
    sys.exit(main())
