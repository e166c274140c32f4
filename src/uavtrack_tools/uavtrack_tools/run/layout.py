"""The processes of a graph: the sim, the UAV processes (one per UAV, or fleet processes) and the base
station, each named as ``ros2 run`` finds it (package, executable) with its ROS arguments. ``run_system``
starts them as ``python -m MODULE --ros-args ...`` (``node_commands``); the bringup's launch files start
the same list through launch_ros, so the two cannot drift."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from uavtrack_tools.ros.layout import default_uav_processes, uav_groups
from uavtrack_tools.run.processes import Child


@dataclass(frozen=True)
class GraphProcess:
    """One process of the graph: its name in a run (``sim``, ``uav1``, ``fleet1``, ``base_station``), its
    executable (``PACKAGE/lib/PACKAGE/EXECUTABLE``, the console script of ``MODULE:main``), the node it is
    (name and namespace; None for a fleet process, which hosts several), the managed nodes it hosts, and
    its remapping rules and parameters over the params file."""

    name: str
    package: str
    executable: str
    module: str
    nodes: tuple[str, ...]
    node_name: str | None = None
    namespace: str = ""
    remaps: tuple[str, ...] = ()
    parameters: tuple[tuple[str, str], ...] = ()
    uavs: tuple[int, ...] = ()

    def ros_arguments(self, params_file: Path) -> list[str]:
        """The arguments after ``--ros-args``: the params file, then the remaps and the parameters."""
        arguments = ["--params-file", str(params_file)]
        for rule in self.remaps:
            arguments += ["-r", rule]
        for name, value in self.parameters:
            arguments += ["-p", f"{name}:={value}"]
        return arguments


def managed_node_names(process_name: str, uavs) -> list[str]:
    """The fully qualified managed nodes of a process: ``/uavK/uav`` for each UAV it hosts, ``/sim``,
    ``/base_station``; none for any other (a tool)."""
    if uavs:
        return [f"/uav{i + 1}/uav" for i in uavs]
    return [f"/{process_name}"] if process_name in ("sim", "base_station") else []


def team_processes(n_uavs: int, use_sim_time: bool = True) -> list[GraphProcess]:
    """A decentralized team's graph: the sim and a member process per UAV (``uavtrack_uav.member``), no base."""
    sim_time = ("use_sim_time", "true" if use_sim_time else "false")
    return [GraphProcess("sim", "uavtrack_sim", "sim", "uavtrack_sim.node", ("/sim",), "sim")] + [
        GraphProcess(f"uav{i + 1}", "uavtrack_uav", "member", "uavtrack_uav.member", (f"/uav{i + 1}/uav",), "uav",
                     f"/uav{i + 1}", (f"__ns:=/uav{i + 1}",), (sim_time,), (i,)) for i in range(n_uavs)]


def graph_processes(n_uavs: int, expected_estimate_subscribers: int, uav_processes: int | None = None,
                    checkpoint: Path | None = None, use_sim_time: bool = True,
                    decentralized: bool = False) -> list[GraphProcess]:
    """The sim, ``uav_processes`` UAV processes (default: ``default_uav_processes``; N means one per UAV),
    the base station (waiting for ``expected_estimate_subscribers`` on its estimate before step 0). Given a
    ``checkpoint`` directory, the sim and the base write their checkpoints in it (``sim.json``,
    ``base_station.json``): a respawned one resumes from it. ``decentralized``: the
    team's graph instead (``team_processes``)."""
    if decentralized:
        return team_processes(n_uavs, use_sim_time)
    sim_time = ("use_sim_time", "true" if use_sim_time else "false")
    k = default_uav_processes(n_uavs) if uav_processes is None else uav_processes
    sim = (("checkpoint_file", str(checkpoint / "sim.json")),) if checkpoint is not None else ()
    processes = [GraphProcess("sim", "uavtrack_sim", "sim", "uavtrack_sim.node", ("/sim",), "sim", parameters=sim)]
    if k == n_uavs:
        processes += [GraphProcess(f"uav{i + 1}", "uavtrack_uav", "uav", "uavtrack_uav.node",
                                   (f"/uav{i + 1}/uav",), "uav", f"/uav{i + 1}", (f"__ns:=/uav{i + 1}",),
                                   (sim_time,), (i,)) for i in range(n_uavs)]
    else:
        for j, group in enumerate(uav_groups(n_uavs, k)):
            name, ids = f"fleet{j + 1}", ",".join(str(i + 1) for i in group)
            processes.append(GraphProcess(name, "uavtrack_uav", "fleet", "uavtrack_uav.fleet",
                                          tuple(managed_node_names(name, group)), None, "",
                                          (f"uav_fleet:__node:={name}",), (sim_time, ("uav_ids", f"[{ids}]")),
                                          tuple(group)))
    base = [sim_time, ("min_estimate_subscribers", str(expected_estimate_subscribers))]
    if checkpoint is not None:
        base.append(("checkpoint_file", str(checkpoint / "base_station.json")))
    processes.append(GraphProcess("base_station", "uavtrack_base", "base_station", "uavtrack_base.node",
                                  ("/base_station",), "base_station", parameters=tuple(base)))
    return processes


def node_commands(scenario, params_file: Path, run_dir: Path, expected_estimate_subscribers: int,
                  uav_processes: int | None = None, checkpoint: Path | None = None) -> list[Child]:
    """The children of a run: ``graph_processes`` as ``python -m MODULE --ros-args ...``, each logging to
    ``run_dir/logs/NAME.log``."""
    processes = graph_processes(scenario.n_uavs, expected_estimate_subscribers, uav_processes, checkpoint,
                                decentralized=scenario.team.decentralized)
    return [Child(p.name, [sys.executable, "-m", p.module, "--ros-args", *p.ros_arguments(params_file)],
                  run_dir / "logs" / f"{p.name}.log", uavs=list(p.uavs)) for p in processes]
