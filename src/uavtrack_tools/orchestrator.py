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
from .processes import Child, remove_orphan_segments, shm_snapshot, stop_all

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
    p.add_argument("--controller", choices=CONTROLLER_NAMES, default=None,
                   help="heading controller (default: the scenario's, osa)")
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
    p.add_argument("--discovery-range", choices=("LOCALHOST", "SUBNET", "SYSTEM_DEFAULT"), default="LOCALHOST",
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE for the run's nodes")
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
                        "(resume_step/resume_x/resume_y/resume_heading) and rejoins the run")
    p.add_argument("--kill", action="append", default=[], metavar="NODE@STEP",
                   help="fault injection: SIGKILL NODE (sim, base_station, uavK) once STEP steps are complete; "
                        "repeatable")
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


def default_uav_processes(n_uavs: int) -> int:
    """One process per UAV for small teams; beyond 4 UAVs, fleet processes of up to 32 UAVs each
    (every process is a DDS participant: start-up, memory and the lockstep chain grow with their count)."""
    return n_uavs if n_uavs <= 4 else math.ceil(n_uavs / 32)


def uav_groups(n_uavs: int, processes: int) -> list[list[int]]:
    """UAV indices 0..N-1 in ``processes`` contiguous blocks whose sizes differ by at most one."""
    bounds = [round(j * n_uavs / processes) for j in range(processes + 1)]
    return [list(range(bounds[j], bounds[j + 1])) for j in range(processes)]


def node_commands(scenario, params_file: Path, run_dir: Path, expected_estimate_subscribers: int,
                  uav_processes: int | None = None) -> list[Child]:
    """The children of a run: sim, the UAV processes (one per UAV, or fleet processes), the base station."""
    py = sys.executable
    ros = ["--ros-args", "--params-file", str(params_file)]
    logs = run_dir / "logs"
    n = scenario.n_uavs
    k = default_uav_processes(n) if uav_processes is None else uav_processes
    children = [Child("sim", [py, "-m", "uavtrack_sim.node", *ros], logs / "sim.log")]
    if k == n:
        for i in range(n):
            children.append(Child(f"uav{i + 1}", [py, "-m", "uavtrack_uav.node", *ros, "-r", f"__ns:=/uav{i + 1}",
                                                  "-p", "use_sim_time:=true"], logs / f"uav{i + 1}.log",
                                  extra={"uavs": [i]}))
    else:
        for j, group in enumerate(uav_groups(n, k)):
            name = f"fleet{j + 1}"
            ids = ",".join(str(i + 1) for i in group)
            children.append(Child(name, [py, "-m", "uavtrack_uav.fleet", *ros, "-r", f"uav_fleet:__node:={name}",
                                         "-p", "use_sim_time:=true", "-p", f"uav_ids:=[{ids}]"],
                                  logs / f"{name}.log", extra={"uavs": group}))
    children.append(Child("base_station", [py, "-m", "uavtrack_base.node", *ros, "-p", "use_sim_time:=true",
                                           "-p", f"min_estimate_subscribers:={expected_estimate_subscribers}"],
                          logs / "base_station.log"))
    return children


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


#: the orchestrator's poll period: its subscriptions queue (keep-all or 1000 deep) while it sleeps
POLL_PERIOD_S = 0.01


#: at most this long in one ``handle_ready``: with many UAVs messages arrive faster than a round takes,
#: and the loop must still get back to supervising the children and noticing progress
HANDLE_BUDGET_S = 0.05


def handle_ready(executor, budget_s: float = HANDLE_BUDGET_S) -> None:
    """Run the callbacks of ``executor`` that are ready now, without waiting, for at most ``budget_s``.

    One round of rclpy's ``wait_for_ready_callbacks(timeout_sec=0)`` takes at most one message per
    subscription and then raises TimeoutException; rounds repeat until one finds nothing or the
    budget is spent (what is left waits in the subscriptions' queues for the next call)."""
    from rclpy.executors import TimeoutException

    deadline = time.monotonic() + budget_s
    handled = True
    while handled and time.monotonic() < deadline:
        handled = False
        try:
            while True:
                handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0.0)
                handler()
                handler.result()    # a callback's exception is raised here
                handled = True
        except TimeoutException:
            pass


def take_messages(node, budget_s: float = HANDLE_BUDGET_S) -> int:
    """Take the queued messages of every subscription of ``node`` and call its callback, directly
    (rcl take, as rclpy's executor does for one message), for at most ``budget_s``; the count taken.

    No wait set is built: with ~100 subscriptions (32 UAVs) rebuilding it for every round of
    ``handle_ready`` was a third of this process's CPU (py-spy)."""
    from rclpy.subscription import Subscription

    deadline = time.monotonic() + budget_s
    taken = 0
    for subscription in list(node.subscriptions):
        with subscription.handle:
            while time.monotonic() < deadline:
                item = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if item is None:
                    break
                if subscription._callback_type is Subscription.CallbackType.MessageOnly:
                    subscription.callback(item[0])
                else:
                    subscription.callback(*item)
                taken += 1
    return taken


#: how often the executor runs the timers, services and clients (the subscriptions are taken directly)
EXECUTOR_PERIOD_S = 0.05


class AbsentNotifier:
    """Tells the base station which UAVs were lost during start-up (its ``absent_uavs`` parameter),
    over its parameter service, as ``ros2 param set`` would; retried until the base accepts."""

    def __init__(self, node, log):
        self.node, self.log = node, log
        self.client = None
        self.future = None
        self.pending: tuple[int, ...] = ()
        self.accepted: tuple[int, ...] = ()

    def update(self, absent: set[int]) -> None:
        from rclpy.parameter import Parameter

        wanted = tuple(sorted(i + 1 for i in absent))
        if self.future is not None and self.future.done():
            result = self.future.result()
            if result is not None and result.results and result.results[0].successful:
                self.accepted = self.pending
            elif result is not None and result.results:
                self.log(f"run_system: warning: the base refused absent_uavs={list(self.pending)}: "
                         f"{result.results[0].reason}")
                self.accepted = self.pending   # not retried: the base said why
            self.future = None
        if wanted == self.accepted or self.future is not None:
            return
        if self.client is None:
            from rclpy.parameter_client import AsyncParameterClient
            self.client = AsyncParameterClient(self.node, "/base_station")
        if self.client.services_are_ready():
            self.pending = wanted
            self.future = self.client.set_parameters(
                [Parameter("absent_uavs", Parameter.Type.INTEGER_ARRAY, list(wanted))])


def run(args) -> int:
    t_start = time.monotonic()
    try:
        scenario = configure(args)
    except ScenarioError as exc:
        print(f"run_system: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    run_dir = args.out or default_run_dir(scenario)
    if run_dir.exists() and any(run_dir.iterdir()):
        print(f"run_system: error: run directory {run_dir} exists and is not empty", file=sys.stderr)
        return EXIT_USAGE
    try:
        claim = claim_domain_id(args.domain_id)
    except RuntimeError as exc:
        print(f"run_system: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    run_dir.mkdir(parents=True, exist_ok=True)
    params_file = write_params_file(scenario, run_dir / "params.yaml")
    env = isolated_environment(claim.domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range
    os.environ.update({name: env[name] for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                    *PROFILE_VARIABLES) if name in env})

    # the handler only records the signal: an exception raised inside an rclpy call (the handler runs
    # wherever the main thread is) comes out as a pybind11 cast error instead of Interrupted
    signals_received: list[str] = []

    def on_signal(signum, _frame):
        signals_received.append(signal.Signals(signum).name)

    executor_due = [0.0]

    def poll(period: float = POLL_PERIOD_S) -> None:
        """Take every queued message, run the timers and services every ``EXECUTOR_PERIOD_S``, then sleep
        ``period``. Polling, not waking per message: rclpy rebuilds its wait set on every wake-up (about
        40 entities with 2 UAVs, 300 with 32), which cost this process a whole core in lockstep."""
        take_messages(node)
        now = time.monotonic()
        if now >= executor_due[0]:
            executor_due[0] = now + EXECUTOR_PERIOD_S
            handle_ready(executor, budget_s=0.01)
        if not signals_received:
            time.sleep(period)
        if signals_received:
            raise Interrupted(signals_received[0])

    old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    import rclpy  # after the environment is set: rclpy reads it at init
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from diagnostic_msgs.msg import DiagnosticArray

    from uavtrack_msgs_py import topics as ros_topics

    from .faultlog import FaultLog
    from .monitor import RunCollector, RunMonitor
    from .supervision import FatalNodeDeath, Supervisor

    shm_before = shm_snapshot()
    children: list[Child] = []
    outcome = {"complete": False, "reason": "", "failed_node": None}
    node = executor = recorder = None
    monitor = collector = faultlog = None
    progress = Progress(scenario.steps, enabled=not args.quiet)
    timings: dict[str, float] = {"started_s": 0.0, "started_unix_s": time.time() - (time.monotonic() - t_start)}
    run_started = None
    try:
        rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        node = Node("run_system", parameter_overrides=[Parameter("use_sim_time", value=True)])
        collector = RunCollector(scenario, scenario.controller, scenario.seed)
        faultlog = FaultLog(scenario.n_uavs, scenario.dt)
        supervisor = Supervisor(scenario, faultlog, env, args.respawn, getattr(args, "kills", []),
                                lambda text: print(text, file=sys.stderr), run_dir=run_dir)
        if not args.no_record:
            from .bag import BagRecorder
            recorder = BagRecorder(node, run_dir / "bag", custom_data={  # the bag alone suffices for analysis
                "uavtrack.scenario": params_file.read_text(), "uavtrack.controller": scenario.controller,
                "uavtrack.seed": str(scenario.seed)})
        if recorder is not None:
            # the contract's topics are subscribed before any node starts: matching overlaps their start-up
            from uavtrack_msgs_py import qos as ros_qos
            for name, type_name in ros_topics.all_topics(scenario.n_uavs).items():
                recorder.expect(name, type_name, ros_qos.of_topic(name))
            recorder.start()
        monitor = RunMonitor(node, collector, recorder)
        monitor.absent = supervisor.absent      # one set: a UAV lost during start-up is not expected
        absent_notifier = AbsentNotifier(node, lambda text: print(text, file=sys.stderr))
        monitor.consume(ros_topics.DIAGNOSTICS, DiagnosticArray, faultlog.on_diagnostics)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # the estimate's subscribers: the sim, the monitor's gate and the recorder
        children = node_commands(scenario, params_file, run_dir, 2 + (recorder is not None), args.uav_processes)
        for child in children:
            child.start(env)
        last_progress, last_done = time.monotonic(), -1
        graph_visible = gate_open = False
        while True:
            poll()
            if not graph_visible and not monitor.lacking_publishers():
                # every publisher is visible from here: start recording
                graph_visible = True
                timings["graph_visible_s"] = time.monotonic() - t_start
            if graph_visible and not gate_open and not monitor.unmatched():
                # every publisher has matched this process's subscriptions: let the base start
                monitor.open_gate()
                gate_open = True
                timings["graph_matched_s"] = time.monotonic() - t_start
            done = collector.steps_completed
            now = time.monotonic()
            if done != last_done:
                if done >= 0 and run_started is None:
                    run_started = now
                    timings["first_estimate_s"] = now - t_start
                last_done, last_progress = done, now
                if done >= 0:
                    progress.show(done, run_started)
            if done >= scenario.steps:
                outcome["complete"] = True
                timings["last_estimate_s"] = now - t_start
                break
            supervisor.inject(children, done)
            try:
                supervisor.check(children, done, collector)
            except FatalNodeDeath as exc:
                outcome.update(reason=str(exc), failed_node=exc.node)
                raise RuntimeError(outcome["reason"]) from exc
            if supervisor.absent:
                absent_notifier.update(supervisor.absent)
            if supervisor.base_dead is not None:
                sim = next(c for c in children if c.name == "sim")
                if not sim.alive():  # realtime: the sim went on to its end without the base
                    outcome.update(reason=supervisor.base_dead + "; the sim finished without it (run incomplete)",
                                   failed_node="base_station")
                    raise RuntimeError(outcome["reason"])
                continue
            if done < 0 and now - t_start > args.startup_timeout:
                lacking = monitor.lacking_publishers()
                unmatched = [] if lacking else monitor.unmatched()
                outcome["reason"] = (f"the graph did not become complete within {args.startup_timeout:g} s "
                                     f"(no publisher seen on: {', '.join(lacking) or 'none'}"
                                     + (f"; not yet matched: {', '.join(unmatched)}" if unmatched else "")
                                     + f"; the base waits for every UAV's initial odometry); see {run_dir / 'logs'}")
                raise RuntimeError(outcome["reason"])
            if done >= 0 and now - last_progress > args.stall_timeout:
                outcome["reason"] = f"no new estimate for {args.stall_timeout:g} s after step {done}"
                raise RuntimeError(outcome["reason"])
        # let the nodes finish on their own (they exit after the last step), then stop stragglers
        deadline = time.monotonic() + 3.0
        while any(c.alive() for c in children) and time.monotonic() < deadline:
            poll()
        progress.close()
        code = EXIT_OK
    except Interrupted as exc:
        progress.close()
        outcome["reason"] = f"interrupted by {exc}"
        code = EXIT_INTERRUPTED
    except RuntimeError as exc:
        progress.close()
        outcome["reason"] = outcome["reason"] or str(exc)
        code = EXIT_FAILED
    finally:
        # from here on, a second Ctrl-C must not cut the clean-up short
        for sig in old_handlers:
            signal.signal(sig, signal.SIG_IGN)
        stop_all(children)
        timings["nodes_stopped_s"] = time.monotonic() - t_start
        bag_summary = None
        if recorder is not None and recorder.writer is not None:
            try:
                bag_summary = recorder.stop()
            except Exception as exc:  # keep going: the summary must still be written
                print(f"run_system: warning: finishing the bag failed: {exc}", file=sys.stderr)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        removed = remove_orphan_segments(shm_before)
        claim.release()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)

    timings["bag_closed_s"] = time.monotonic() - t_start
    wall = time.monotonic() - t_start
    summary = summarise(scenario, collector, outcome, wall, children, claim.domain_id, run_dir,
                        recorder is not None, removed, bag_summary)
    if faultlog is not None:
        summary.update(faultlog.summary())
        for child in children:
            if child.extra.get("previous"):
                summary["nodes"][child.name]["previous_processes"] = child.extra["previous"]
                summary["nodes"][child.name]["restarts"] = child.restarts
    if collector is not None and collector.steps_completed >= 1 and not args.no_plots:
        try:
            from uavtrack_core.plots import plot_run
            summary["plots"] = [str(p.relative_to(run_dir)) for p in plot_run(collector.run(), run_dir)]
        except Exception as exc:
            print(f"run_system: warning: plotting failed: {exc}", file=sys.stderr)
    timings["plots_done_s"] = time.monotonic() - t_start
    summary["timings"] = timings
    write_json_atomic(run_dir / "summary.json", summary)
    print_summary(summary, run_dir)
    if code == EXIT_FAILED:
        print(f"run_system: error: {outcome['reason']}", file=sys.stderr)
    return code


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
