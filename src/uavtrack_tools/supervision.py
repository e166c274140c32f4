"""What the orchestrator does when a node dies (issue 5), as one small policy object.

* A UAV node exits with a non-zero code (crash, SIGKILL): the fault is recorded
  (which UAV, at which step, the exit code) and the run goes on without it; the
  base closes its steps with the remaining UAVs. With ``--respawn`` the node is
  started again (at most ``MAX_RESPAWNS`` times per UAV) with ``resume_step`` R =
  the last step of its odometry the orchestrator received and ``resume_x``,
  ``resume_y``, ``resume_heading`` = that odometry, so it continues from where
  it was seen last (see ``uavtrack_uav.node``).
* A UAV node dies during start-up (before the first estimate): the same, and
  without ``--respawn`` it is *absent*: the graph is complete without its topics,
  and the base is told (its ``absent_uavs`` parameter) to start without it. With
  ``--respawn`` it is started afresh from the scenario's initial state and joins.
* The base station dies: in lockstep nothing can advance, so the run stops at
  once; in realtime the sim and the UAVs go on (the UAVs apply their command-loss
  failsafe) until the sim finishes. Either way the run is incomplete (exit 1,
  ``failed_node`` = base_station). During start-up it is fatal at once in both modes.
* The sim dies: fatal at once (exit 1).
* ``--kill NODE@STEP`` (fault injection for tests and demonstrations): SIGKILL
  NODE once the run has completed STEP steps.
"""

from __future__ import annotations

import math
import re
import signal

import numpy as np

MAX_RESPAWNS = 3
KILL_SPEC = re.compile(r"^(sim|base_station|uav[1-9][0-9]*)@([0-9]+)$")


class FatalNodeDeath(RuntimeError):
    def __init__(self, reason: str, node: str):
        super().__init__(reason)
        self.node = node


def parse_kill(spec: str, n_uavs: int, steps: int) -> tuple[str, int]:
    """``"uav2@100"`` -> ``("uav2", 100)``; ValueError with the allowed form otherwise."""
    m = KILL_SPEC.match(spec)
    if not m:
        raise ValueError(f"--kill {spec!r}: expected NODE@STEP with NODE one of sim, base_station, uav1..uav{n_uavs}")
    name, step = m.group(1), int(m.group(2))
    if name.startswith("uav") and int(name[3:]) > n_uavs:
        raise ValueError(f"--kill {spec!r}: there are only {n_uavs} UAVs")
    if not 1 <= step < steps:
        raise ValueError(f"--kill {spec!r}: STEP must be in [1, {steps - 1}]")
    return name, step


def resume_arguments(collector, index: int, done: int) -> list[str] | None:
    """``-p resume_*`` arguments from UAV ``index``'s last odometry seen; ``[]`` (a fresh start) if the
    run has not passed step 0; None if it has and no odometry was seen."""
    have = np.flatnonzero(np.isfinite(collector.headings[:, index]))
    if have.size == 0:
        return [] if done <= 0 else None
    step = int(have[-1])
    x, y = (float(v) for v in collector.positions[step, index])
    heading = float(collector.headings[step, index])
    if step == 0 or not all(math.isfinite(v) for v in (x, y, heading)):
        return [] if step == 0 else None
    return ["-p", f"resume_step:={step}", "-p", f"resume_x:={x!r}", "-p", f"resume_y:={y!r}",
            "-p", f"resume_heading:={heading!r}"]


class Supervisor:
    def __init__(self, scenario, faultlog, env: dict, respawn: bool, kills: list[tuple[str, int]], log):
        self.scenario, self.faultlog, self.env = scenario, faultlog, env
        self.respawn, self.kills = respawn, list(kills)
        self.log = log
        self.base_dead: str | None = None
        self.handled: set[tuple[str, int]] = set()
        self.respawns: dict[str, int] = {}
        self.absent: set[int] = set()      # UAV indices lost during start-up and not respawned

    def inject(self, children, done: int) -> None:
        for name, step in list(self.kills):
            if done >= step:
                self.kills.remove((name, step))
                for child in children:
                    if child.name == name and child.alive():
                        child.signal(signal.SIGKILL)
                        self.faultlog.add(done, "killed_on_request", name, f"SIGKILL (--kill {name}@{step})",
                                          pid=child.pid)
                        self.log(f"run_system: fault injection: SIGKILL {name} (pid {child.pid}) after step {done}")

    def check(self, children, done: int, collector) -> None:
        """React to every child that exited with a non-zero code since the last call
        (``done``: the steps completed, -1 during start-up)."""
        for child in children:
            code = child.poll()
            if code is None or code == 0 or (child.name, child.pid) in self.handled:
                continue
            self.handled.add((child.name, child.pid))
            step = max(done, 0)
            if child.name.startswith("uav"):
                self.uav_died(child, code, done, collector)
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

    def uav_died(self, child, code: int, done: int, collector) -> None:
        index = int(child.name[3:]) - 1
        pid = child.pid
        step = max(done, 0)
        when = "during start-up" if done < 0 else f"after step {step}"
        count = self.respawns.get(child.name, 0)
        args = resume_arguments(collector, index, done) if self.respawn and count < MAX_RESPAWNS else None
        if args is None:
            if done < 0:
                self.absent.add(index)
            self.faultlog.add(step, "node_died", child.name, "tracking with the remaining UAVs"
                              + (" (the base starts without it)" if done < 0 else ""), exit_code=code, pid=pid,
                              **({"during_startup": True} if done < 0 else {}))
            self.log(f"run_system: node {child.name} (pid {pid}) exited with code {code} {when}; "
                     f"continuing without it")
            return
        base_argv = child.extra.setdefault("argv", list(child.argv))
        child.argv = base_argv + args
        child.extra.setdefault("previous", []).append({"pid": pid, "exit_code": code, "after_step": step})
        child.start(self.env)
        child.restarts += 1
        self.respawns[child.name] = count + 1
        how = f"resuming after step {args[1].split(':=')[1]}" if args else "starting afresh from its initial state"
        self.faultlog.add(step, "node_died", child.name, f"respawned as pid {child.pid}, {how}",
                          exit_code=code, pid=pid, **({"during_startup": True} if done < 0 else {}))
        self.log(f"run_system: node {child.name} (pid {pid}) exited with code {code} {when}; "
                 f"respawned (pid {child.pid}) {how}")
