"""The processes of a run: the sim, the UAV processes (one per UAV, or fleet processes), the base."""

from __future__ import annotations

import sys
from pathlib import Path

from uavtrack_tools.ros.layout import default_uav_processes, uav_groups
from uavtrack_tools.run.processes import Child


def node_commands(scenario, params_file: Path, run_dir: Path, expected_estimate_subscribers: int,
                  uav_processes: int | None = None, checkpoint: Path | None = None) -> list[Child]:
    """The children of a run: sim, the UAV processes (one per UAV, or fleet processes), the base station
    (writing its checkpoint to ``checkpoint``, if given: a respawned base resumes from it)."""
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
                                  uavs=[i]))
    else:
        for j, group in enumerate(uav_groups(n, k)):
            name = f"fleet{j + 1}"
            ids = ",".join(str(i + 1) for i in group)
            children.append(Child(name, [py, "-m", "uavtrack_uav.fleet", *ros, "-r", f"uav_fleet:__node:={name}",
                                         "-p", "use_sim_time:=true", "-p", f"uav_ids:=[{ids}]"],
                                  logs / f"{name}.log", uavs=group))
    base = [py, "-m", "uavtrack_base.node", *ros, "-p", "use_sim_time:=true",
            "-p", f"min_estimate_subscribers:={expected_estimate_subscribers}"]
    if checkpoint is not None:
        base += ["-p", f"checkpoint_file:={checkpoint}"]
    children.append(Child("base_station", base, logs / "base_station.log"))
    return children
