"""The graph a launch file starts, from its launch arguments: the scenario (the params file, then the
arguments over it, validated as ``run_system`` validates its options), written as the effective params
file, and the processes ``uavtrack_tools.run.layout`` plans for it, the very list ``run_system`` starts.

The launch files (``launch/uavtrack.launch.py`` and its XML twin) turn it into launch_ros actions; this
module imports nothing of launch, so it is tested without it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from uavtrack_bringup.paths import scenario_file
from uavtrack_core.scenario import MODES, ScenarioError, write_params_file
from uavtrack_tools.run.layout import GraphProcess, graph_processes
from uavtrack_tools.run.options import run_scenario

#: (name, default, description) of every launch argument; an empty default keeps the params file's value
ARGUMENTS = (
    ("params_file", "", "scenario params file (ROS 2 params-file format); default: the installed paper scenario"),
    ("uavs", "", "number of UAVs (the default formation); default: the params file's"),
    ("controller", "", "heading controller (none, osa, mem, ...); default: the params file's"),
    ("seed", "", "the run's seed (every random stream is spawned from it); default: the params file's"),
    ("steps", "", "number of steps; default: the params file's"),
    ("mode", "", f"time mode ({' or '.join(MODES)}); default: the params file's"),
    ("rate", "", "realtime rate factor (steps of dt per dt / rate wall seconds); default: the params file's"),
    ("architecture", "", "team.architecture: centralized (a base station) or decentralized (no base "
                         "station); default: the params file's"),
    ("links", "", "team.links of a decentralized team (full, ring or range); default: the params file's"),
    ("use_sim_time", "true", "the UAVs and the base follow the sim's /clock (true or false)"),
    ("uav_processes", "", "UAV processes: N for a process per UAV, fewer for fleet processes; default: the "
                          "run_system default for the machine"),
    ("autostart", "true", "the lifecycle manager brings every node to active at once (true or false)"),
    ("startup_timeout", "60.0", "seconds the lifecycle manager waits for the graph to come up"),
)


@dataclass
class LaunchGraph:
    """The processes to start, their params file and the managed nodes the lifecycle manager brings up."""

    processes: list[GraphProcess]
    params_file: Path
    managed_nodes: list[str]
    autostart: bool
    startup_timeout: float


def _number(values: dict, name: str, kind):
    text = values.get(name, "").strip()
    if not text:
        return None
    try:
        return kind(text)
    except ValueError:
        raise ScenarioError(f"launch argument '{name}' must be {'an integer' if kind is int else 'a number'}, "
                            f"got '{text}'", name) from None


def _flag(values: dict, name: str) -> bool:
    text = values.get(name, "true").strip().lower()
    if text not in ("true", "false"):
        raise ScenarioError(f"launch argument '{name}' must be true or false, got '{text}'", name)
    return text == "true"


def launch_graph(values: dict[str, str], out_dir: Path) -> LaunchGraph:
    """The graph of the launch arguments ``values`` (name -> text); the effective params file is written to
    ``out_dir/params.yaml``. A bad argument is a ScenarioError naming it; nothing is written then."""
    params_file = Path(values.get("params_file") or scenario_file())
    if not params_file.is_file():
        raise ScenarioError(f"launch argument 'params_file': no such file '{params_file}'", "params_file")
    scenario = run_scenario(params_file, seed=_number(values, "seed", int), steps=_number(values, "steps", int),
                            mode=values.get("mode") or None, rate=_number(values, "rate", float),
                            uavs=_number(values, "uavs", int), controller=values.get("controller") or None,
                            architecture=values.get("architecture") or None, links=values.get("links") or None)
    uav_processes = _number(values, "uav_processes", int)
    if uav_processes is not None and not 1 <= uav_processes <= scenario.n_uavs:
        raise ScenarioError(f"launch argument 'uav_processes' must be in [1, N = {scenario.n_uavs}], got "
                            f"{uav_processes}", "uav_processes")
    timeout = _number(values, "startup_timeout", float)
    if timeout is None or not timeout > 0:
        raise ScenarioError(f"launch argument 'startup_timeout' must be positive, got '{values.get('startup_timeout')}'",
                            "startup_timeout")
    # the base's estimate waits for its one subscriber here, the sim (no recorder or monitor in a launch)
    processes = graph_processes(scenario.n_uavs, 1, uav_processes, use_sim_time=_flag(values, "use_sim_time"),
                                decentralized=scenario.team.decentralized)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = write_params_file(scenario, out_dir / "params.yaml")
    nodes = [node for process in processes for node in process.nodes]
    return LaunchGraph(processes, written, nodes, _flag(values, "autostart"), timeout)
