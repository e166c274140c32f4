"""What the orchestrator does when a node dies, as one small policy object.

* A UAV node exits with a non-zero code (crash, SIGKILL): the fault is recorded
  (which UAV, at which step, the exit code) and the run goes on without it; the
  base closes its steps with the remaining UAVs. With ``--respawn`` the node is
  started again (at most ``MAX_RESPAWNS`` times per UAV) with ``resume_step`` R =
  the last step of its odometry the orchestrator received and ``resume_x``,
  ``resume_y``, ``resume_heading`` = that odometry, so it continues from where
  it was seen last (see ``uavtrack_uav.node``).
* A decentralized team's member dies: the same; its peers and the sim time out on it
  (``system.step_timeout``) and go on. With ``--respawn`` the new member rejoins from a peer's estimate
  (``uavtrack_uav.member``); the sim waits for it again once it has published its estimate.
* A UAV node dies during start-up (before the first estimate): the same, and
  without ``--respawn`` it is *absent*: the graph is complete without its topics,
  and the base is told (its ``absent_uavs`` parameter) to start without it. With
  ``--respawn`` it is started afresh from the scenario's initial state and joins.
* Lockstep, a UAV respawned mid-run: simulated time can wait, so the base is told
  (its ``respawning_uavs`` parameter) to keep waiting for it, without a step
  timeout, until its odometry has caught up with the step being collected or
  ``startup_timeout`` has passed since the restart; then the usual rules apply.
* The base station dies: with ``--respawn`` it is started again (at most ``MAX_RESPAWNS``
  times) and resumes from the checkpoint it wrote after its last closed step
  (``uavtrack_base.checkpoint``; during start-up, before any, it starts afresh):
  in lockstep the sim waits for it, as for a UAV, so the outage costs wall time, not
  steps; in realtime the sim and the UAVs go on meanwhile (the UAVs fly their
  command-loss failsafe) and the outage's steps go without commands. Each outage is
  in summary.json's ``base_outages``. Without ``--respawn``: in lockstep nothing can
  advance, so the run stops at once; in realtime the sim and the UAVs go on until the
  sim finishes; either way the run is incomplete (exit 1, ``failed_node`` =
  base_station), and during start-up it is fatal at once in both modes.
* The sim dies: with ``--respawn`` (one target or many) it is started again (at most ``MAX_RESPAWNS`` times)
  and resumes from the checkpoint it wrote after its last step (``uavtrack_sim.checkpoint``): in
  lockstep every UAV is waited for as a respawned one meanwhile (no step timeout: the UAVs cannot
  measure without the truth), so the run equals the fault-free one; in realtime the steps that
  passed while it was dead are drawn but never published. Each outage is in summary.json's
  ``sim_outages``. Without ``--respawn``: fatal at once (exit 1).
* Warm spares (``--respawn``): from the start of the run, the sim and the base each have a warm spare (``processes``: the restarted command's process, its imports done, held before ``rclpy.init``,
  so in no ROS graph), and the restart lets it through its gate instead of starting Python afresh: the
  interpreter's and the modules' start-up (1-1.8 s of a restart on a loaded machine) is out of the
  recovery. A new spare is started once the outage has closed (not while the restarted node discovers the
  graph: it would take the CPU that discovery needs). A UAV's restart takes resume parameters known only
  at its death, so it is started afresh.
* ``--kill NODE@STEP`` (fault injection for tests and demonstrations): the process
  of NODE SIGKILLs itself when it is about to begin step STEP + 1 (a UAV before it
  flies it, the base before it closes it, the sim before it publishes it), so the
  fault lands at that step, not where the orchestrator's view of the run is.
"""

from __future__ import annotations

import math
import re
import signal
import time
from pathlib import Path

import numpy as np

from uavtrack_core.files import write_atomic
from uavtrack_tools.run.processes import PreviousProcess

MAX_RESPAWNS = 3
KILL_SPEC = re.compile(r"^(sim|base_station|uav[1-9][0-9]*|fleet[1-9][0-9]*)@([0-9]+)$")


class FatalNodeDeath(RuntimeError):
    def __init__(self, reason: str, node: str):
        super().__init__(reason)
        self.node = node


def parse_kill(spec: str, n_uavs: int, steps: int) -> tuple[str, int]:
    """``"uav2@100"`` -> ``("uav2", 100)``; ValueError with the allowed form otherwise."""
    m = KILL_SPEC.match(spec)
    if not m:
        raise ValueError(f"--kill {spec!r}: expected NODE@STEP with NODE one of sim, base_station, uav1..uav{n_uavs} "
                         f"(the process hosting that UAV), fleetK (a fleet process)")
    name, step = m.group(1), int(m.group(2))
    if name.startswith("uav") and int(name[3:]) > n_uavs:
        raise ValueError(f"--kill {spec!r}: there are only {n_uavs} UAVs")
    if not 1 <= step < steps:
        raise ValueError(f"--kill {spec!r}: STEP must be in [1, {steps - 1}]")
    return name, step


def resume_parameters(collector, index: int, done: int) -> dict | None:
    """UAV ``index``'s ``resume_*`` parameters from its last odometry seen; ``{}`` (a fresh start) if it
    was seen only at step 0, or not at all while the run has not passed step 0; None if it cannot resume."""
    collector.sync()
    have = np.flatnonzero(np.isfinite(collector.headings[:, index]))
    if have.size == 0:
        return {} if done <= 0 else None
    step = int(have[-1])
    x, y = (float(v) for v in collector.positions[step, index])
    heading = float(collector.headings[step, index])
    if step == 0 or not all(math.isfinite(v) for v in (x, y, heading)):
        return {} if step == 0 else None
    return {"resume_step": step, "resume_x": x, "resume_y": y, "resume_heading": heading}


def write_resume_file(path: Path, resumes: dict[int, dict]) -> Path:
    """A params file with one node-specific section ``/uavK/uav`` per resuming UAV (index -> parameters)."""
    def write(stream):
        stream.write("# resume parameters of a respawned UAV process (written by run_system)\n")
        for index, parameters in sorted(resumes.items()):
            if parameters:
                stream.write(f"/uav{index + 1}/uav:\n  ros__parameters:\n")
                for name, value in parameters.items():
                    stream.write(f"    {name}: {value!r}\n")
    return write_atomic(path, write)


def restarted_argv(child) -> list[str]:
    """The command line of a restarted sim or base: it brings itself up (the run's start-up is past)."""
    return child.planned_argv + ["-p", "autostart:=true"]


def hosted_uavs(child) -> list[int]:
    """The UAV indices a child process hosts (empty: the sim or the base)."""
    return child.uavs


def arm_kills(children, kills: list[tuple[str, int]]) -> dict[str, tuple[str, int]]:
    """Give the process each ``--kill NODE@STEP`` names the variable that makes it SIGKILL itself after
    STEP (``uavtrack_msgs_py.runtime.kill_if_past``); process name -> (NODE, STEP). ValueError if no
    process is NODE or hosts it, or one process is named twice."""
    from uavtrack_msgs_py.runtime import KILL_AFTER_STEP_VARIABLE

    armed: dict[str, tuple[str, int]] = {}
    for name, step in kills:
        uav = int(name[3:]) - 1 if name.startswith("uav") else None
        targets = [c for c in children if c.name == name or uav in hosted_uavs(c)]
        if not targets:
            raise ValueError(f"--kill {name}@{step}: no process of this run is {name} or hosts it "
                             f"(its processes: {', '.join(c.name for c in children)})")
        child = targets[0]
        if child.name in armed:
            first, at = armed[child.name]
            raise ValueError(f"--kill {name}@{step}: process {child.name} is already killed by --kill {first}@{at}")
        child.env[KILL_AFTER_STEP_VARIABLE] = str(step)
        armed[child.name] = (name, step)
    return armed


class Supervisor:
    def __init__(self, scenario, faultlog, env: dict, respawn: bool, armed: dict[str, tuple[str, int]], log,
                 run_dir: Path | None = None, catch_up_timeout: float = 60.0):
        self.run_dir, self.catch_up_timeout = run_dir, catch_up_timeout
        self.scenario, self.faultlog, self.env = scenario, faultlog, env
        self.respawn = respawn
        self.log = log
        self.base_dead: str | None = None
        self.handled: set[tuple[str, int]] = set()
        self.respawns: dict[str, int] = {}
        self.armed = dict(armed)   # process name -> its --kill (NODE, STEP) (``arm_kills``)
        self.absent: set[int] = set()      # UAV indices lost during start-up and not respawned
        # lockstep: UAV index -> (the step its new process must report, monotonic deadline)
        self.respawning: dict[int, tuple[int, float]] = {}
        self.outages: list[dict] = []      # the base's: died after step, when, recovered at which step
        self.sim_outages: list[dict] = []  # the sim's, the same
        self.spares_lost: set[str] = set()  # the processes whose warm spare died: not replaced

    def restartable(self, name: str) -> bool:
        """Whether ``--respawn`` restarts the sim or base process ``name`` from its checkpoint."""
        return self.respawn and name in ("base_station", "sim")

    def keep_spares(self, children) -> None:
        """With ``--respawn``: a warm spare for the sim and the base, each while it has restarts left and no
        outage of its is open (``processes.Child.start_spare``)."""
        if not self.respawn:
            return
        open_outages = {name for name, outages in (("base_station", self.outages), ("sim", self.sim_outages))
                        if any("recovered_s" not in o for o in outages)}
        for child in children:
            if not self.restartable(child.name) or child.name in open_outages or not child.alive():
                continue
            if child.spare is not None and child.spare.poll() is not None:
                self.log(f"run_system: warning: the warm spare of {child.name} (pid {child.spare.pid}) exited "
                         f"with code {child.spare.returncode}; its next restart starts afresh")
                self.spares_lost.add(child.name)
                child.spare = None
            count = self.respawns.get(child.name, 0)
            if child.spare is None and child.name not in self.spares_lost and count < MAX_RESPAWNS:
                gate = (self.run_dir or Path(".")) / "respawn" / f"{child.name}_spare{count + 1}.gate"
                child.start_spare(self.env, restarted_argv(child), gate)

    def caught_up(self, collector, done: int) -> None:
        """Stop waiting for the respawned UAVs that have flown two steps past the one completed when they
        died (from then on the base waits for them as for any live UAV), or whose deadline passed (then
        they are waited for no longer)."""
        for i, (step, deadline) in list(self.respawning.items()):
            last = collector.last_odometry_step(i)
            if last >= step:
                del self.respawning[i]
            elif time.monotonic() > deadline:
                del self.respawning[i]
                self.log(f"run_system: warning: respawned uav{i + 1} has not caught up within "
                         f"{self.catch_up_timeout:g} s (odometry at step {last}, run at {done}); not waited for")

    def killed_on_request(self, child, code: int) -> None:
        """Record the death of an armed process by its own SIGKILL; its next start is not armed."""
        from uavtrack_msgs_py.runtime import KILL_AFTER_STEP_VARIABLE
        name, step = self.armed.pop(child.name, (None, 0))
        child.env.pop(KILL_AFTER_STEP_VARIABLE, None)
        if name is None or code != -signal.SIGKILL:
            return
        self.faultlog.add(step, "killed_on_request", name, f"SIGKILL (--kill {name}@{step})", pid=child.pid)
        self.log(f"run_system: fault injection: {name} (process {child.name}, pid {child.pid}) SIGKILLed itself "
                 f"after step {step}")

    def new_deaths(self, children) -> list:
        """The children that have exited with a non-zero code that ``check`` has not handled yet."""
        return [c for c in children if c.poll() not in (None, 0) and (c.name, c.pid) not in self.handled]

    def check(self, children, done: int, collector) -> None:
        """React to every child that exited with a non-zero code since the last call
        (``done``: the steps completed, -1 during start-up); then keep the warm spares (``keep_spares``)."""
        for child in self.new_deaths(children):
            code = child.poll()
            self.handled.add((child.name, child.pid))
            self.killed_on_request(child, code)
            step = max(done, 0)
            if hosted_uavs(child):
                self.uav_process_died(child, code, done, collector)
            elif child.name == "base_station" and self.respawn and self.respawns.get(child.name, 0) < MAX_RESPAWNS:
                self.restart_base(child, code, done)
            elif child.name == "sim" and self.restartable("sim") and self.respawns.get(child.name, 0) < MAX_RESPAWNS:
                self.restart_sim(child, code, done)
            elif done < 0:
                reason = f"node {child.name} (pid {child.pid}) exited with code {code} during start-up"
                self.faultlog.add(step, "node_died", child.name, "run stopped", exit_code=code, pid=child.pid,
                                  during_startup=True)
                raise FatalNodeDeath(reason, child.name)
            elif child.name == "base_station" and self.scenario.mode == "realtime":
                self.base_dead = f"node base_station (pid {child.pid}) exited with code {code} after step {step}"
                self.faultlog.add(step, "node_died", "base_station", "run incomplete; sim and UAVs go on "
                                  "(UAV command-loss failsafe)", exit_code=code, pid=child.pid)
                self.log(f"run_system: {self.base_dead}; realtime: letting the sim finish")
            else:
                reason = f"node {child.name} (pid {child.pid}) exited with code {code}"
                self.faultlog.add(step, "node_died", child.name, "run stopped", exit_code=code, pid=child.pid)
                raise FatalNodeDeath(reason, child.name)
        self.keep_spares(children)

    def restart_base(self, child, code: int, done: int) -> None:
        """Start the base again (``--respawn``): it brings itself up and resumes from its checkpoint."""
        pid, step = child.pid, max(done, 0)
        count = self.respawns.get(child.name, 0)
        child.argv = restarted_argv(child)
        child.previous.append(PreviousProcess(pid, code, step))
        child.start(self.env)
        child.restarts += 1
        self.respawns[child.name] = count + 1
        startup = {"during_startup": True} if done < 0 else {}
        how = "starting afresh" if done < 0 else "resuming from its checkpoint"
        self.faultlog.add(step, "node_died", "base_station", f"respawned as pid {child.pid}, {how}",
                          exit_code=code, pid=pid, **startup)
        self.outages.append({"died_after_step": done, "pid": pid, "exit_code": code, "respawned_pid": child.pid,
                             "warm_spare": child.from_spare, "seen_unix_s": time.time(),
                             "died_monotonic": time.monotonic()})
        when = "during start-up" if done < 0 else f"after step {step}"
        self.log(f"run_system: base_station (pid {pid}) exited with code {code} {when}; respawned (pid {child.pid}"
                 f"{', a warm spare' if child.from_spare else ''}), {how}")

    def restart_sim(self, child, code: int, done: int) -> None:
        """Start the sim again (``--respawn``): it brings itself up and resumes from its checkpoint. In
        lockstep every UAV is waited for without a step timeout until it has flown two steps on."""
        pid, step = child.pid, max(done, 0)
        child.argv = restarted_argv(child)
        child.previous.append(PreviousProcess(pid, code, step))
        child.start(self.env)
        child.restarts += 1
        self.respawns[child.name] = self.respawns.get(child.name, 0) + 1
        if done >= 0 and self.scenario.mode == "lockstep":
            deadline = time.monotonic() + self.catch_up_timeout
            self.respawning.update({i: (min(done + 2, self.scenario.steps), deadline)
                                    for i in range(self.scenario.n_uavs) if i not in self.absent})
        startup = {"during_startup": True} if done < 0 else {}
        self.faultlog.add(step, "node_died", "sim", f"respawned as pid {child.pid}, resuming from its checkpoint",
                          exit_code=code, pid=pid, **startup)
        self.sim_outages.append({"died_after_step": done, "pid": pid, "exit_code": code,
                                 "respawned_pid": child.pid, "warm_spare": child.from_spare,
                                 "seen_unix_s": time.time(), "died_monotonic": time.monotonic()})
        self.log(f"run_system: sim (pid {pid}) exited with code {code} after step {step}; respawned "
                 f"(pid {child.pid}{', a warm spare' if child.from_spare else ''}), resuming from its checkpoint")

    def base_recovered(self, done: int) -> None:
        """Close the open outage (the base's or the sim's) once an estimate past the step it died after has
        arrived."""
        for outage in self.outages + self.sim_outages:
            if "recovered_s" not in outage and done > outage["died_after_step"]:
                outage["recovered_s"] = time.monotonic() - outage["died_monotonic"]
                outage["recovered_unix_s"] = time.time()
                outage["first_step_after"] = done

    def outage_summary(self, collector, outages: list[dict] | None = None) -> list[dict]:
        """summary.json's ``base_outages`` (or, given ``sim_outages``, those): when the node died, how long
        until the run went on, the steps that went without an estimate (realtime: commands not sent, or
        truth not published: ``steps_missed``) and the filter's NEES over the steps after it (about 4:
        consistent)."""
        from uavtrack_core.metrics import nees

        out = []
        run = collector.run() if collector is not None and collector.steps_completed >= 1 else None
        for outage in self.outages if outages is None else outages:
            entry = {k: v for k, v in outage.items() if k != "died_monotonic"}
            after = outage["died_after_step"]
            if run is not None and after >= 0:
                if outages is None:
                    missing = collector.steps_without_estimate()
                    entry["steps_without_commands"] = len([k for k in missing if k > after])
                else:               # the steps whose truth was never published
                    entry["steps_missed"] = steps_without_truth(collector, after)
                values = nees(run)[after + 1:]
                values = values[np.isfinite(values)]
                entry["nees_after_outage"] = float(np.mean(values)) if values.size else None
            out.append(entry)
        return out

    def uav_process_died(self, child, code: int, done: int, collector) -> None:
        """A process of UAV nodes died: its UAVs are lost (absent if before the first estimate), or the
        process is restarted (``--respawn``) with each UAV resuming from its last odometry seen."""
        indices = hosted_uavs(child)
        pid = child.pid
        if hasattr(collector, "mark_down"):       # a team's steps close without it until it is back
            collector.mark_down(indices)
        step = max(done, 0)
        when = "during start-up" if done < 0 else f"after step {step}"
        names = ", ".join(f"uav{i + 1}" for i in indices)
        startup = {"during_startup": True} if done < 0 else {}
        process = {"process": child.name} if child.name != f"uav{indices[0] + 1}" or len(indices) > 1 else {}
        count = self.respawns.get(child.name, 0)
        resumes = None
        if self.respawn and count < MAX_RESPAWNS:
            resumes = {i: resume_parameters(collector, i, done) for i in indices}
            if any(r is None for r in resumes.values()):
                resumes = None
        if resumes is None:
            if done < 0:
                self.absent.update(indices)
            for i in indices:
                self.faultlog.add(step, "node_died", f"uav{i + 1}", "tracking with the remaining UAVs"
                                  + (" (the base starts without it)" if done < 0 else ""), exit_code=code, pid=pid,
                                  **process, **startup)
            self.log(f"run_system: process {child.name} (pid {pid}, {names}) exited with code {code} {when}; "
                     f"continuing without {'it' if len(indices) == 1 else 'them'}")
            return
        # a restarted process brings its nodes up itself: the run's start-up sequence is long past
        extra = ["-p", "autostart:=true"]
        if any(resumes.values()):
            resume_dir = (self.run_dir or Path(".")) / "respawn"
            extra += ["--params-file", str(write_resume_file(resume_dir / f"{child.name}_{count + 1}.yaml", resumes))]
        child.argv = child.planned_argv + extra
        child.previous.append(PreviousProcess(pid, code, step))
        child.start(self.env)
        child.restarts += 1
        self.respawns[child.name] = count + 1
        if done >= 0 and self.scenario.mode == "lockstep":
            deadline = time.monotonic() + self.catch_up_timeout
            # the dead process may have flown step done + 1 already: the new one has caught up at done + 2
            self.respawning.update({i: (min(done + 2, self.scenario.steps), deadline) for i in indices})
        for i in indices:
            resume = resumes[i]
            how = (f"resuming after step {resume['resume_step']}" if resume
                   else "starting afresh from its initial state")
            self.faultlog.add(step, "node_died", f"uav{i + 1}", f"respawned as pid {child.pid}, {how}",
                              exit_code=code, pid=pid, **process, **startup)
        self.log(f"run_system: process {child.name} (pid {pid}, {names}) exited with code {code} {when}; "
                 f"respawned (pid {child.pid})")


def steps_without_truth(collector, after: int) -> int:
    """The steps after ``after`` (up to the last completed) of which no truth arrived."""
    steps = range(after + 1, collector.steps_completed + 1)
    if collector.scenario.multi_target:
        return sum(k not in collector.targets_truth for k in steps)
    return int(np.sum(~np.isfinite(collector.truth[after + 1:collector.steps_completed + 1, 0])))


class UavListParameter:
    """Keeps one of the base station's UAV-list parameters (``absent_uavs``: lost during start-up;
    ``respawning_uavs``: restarted, waited for) equal to a set of UAV indices, over its parameter
    service, as ``ros2 param set`` would; retried until the base accepts."""

    def __init__(self, node, log, name: str):
        self.node, self.log, self.name = node, log, name
        self.client = None
        self.future = None
        self.pending: tuple[int, ...] = ()
        self.accepted: tuple[int, ...] = ()

    def connect(self) -> None:
        """Create the parameter client now (its discovery of the base's services can take a while: a
        respawn must not wait for it while the base waits for the dead UAV)."""
        if self.client is None:
            from rclpy.parameter_client import AsyncParameterClient
            self.client = AsyncParameterClient(self.node, "/base_station")

    def update(self, indices) -> None:
        from rclpy.parameter import Parameter

        wanted = tuple(sorted(i + 1 for i in indices))
        if self.future is not None and self.future.done():
            result = self.future.result()
            if result is not None and result.results and result.results[0].successful:
                self.accepted = self.pending
            elif result is not None and result.results:
                self.log(f"run_system: warning: the base refused {self.name}={list(self.pending)}: "
                         f"{result.results[0].reason}")
                self.accepted = self.pending   # not retried: the base said why
            self.future = None
        if wanted == self.accepted or self.future is not None:
            return
        self.connect()
        if self.client.services_are_ready():
            self.pending = wanted
            self.future = self.client.set_parameters(
                [Parameter(self.name, Parameter.Type.INTEGER_ARRAY, list(wanted))])
