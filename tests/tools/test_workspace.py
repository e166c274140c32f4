"""The repository as a ROS 2 workspace: colcon (from PyPI) builds every package of src/, plain and with
--symlink-install, into an install space where ``ros2 run`` and ``ros2 launch`` find what they expect;
the orchestrator started from the install space runs the graph to the same result as the checkout's.

The workspace is the repository's tracked files copied under ``ws/src/uavtrack`` (a clone's content), built
with the environment's Python (the PyPI ROS wheels, the dependencies), nothing installed by hand."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from uavtrack_bringup.launch_graph import ARGUMENTS
from uavtrack_tools.run.layout import graph_processes

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(manifest.parent.name for manifest in (ROOT / "src").glob("*/package.xml"))
COLCON = Path(sys.executable).with_name("colcon")
#: every process kind of a graph: one per UAV, fleets, a decentralized team
GRAPH_PROCESSES = graph_processes(2, 1, 2) + graph_processes(3, 1, 1) + graph_processes(2, 1, decentralized=True)
#: every executable of the install space, as ``ros2 run PACKAGE EXECUTABLE`` names it
EXECUTABLES = sorted({(p.package, p.executable) for p in GRAPH_PROCESSES}
                     | {("uavtrack_bringup", "run_system"), ("uavtrack_tools", "uavtrack"),
                        ("uavtrack_tools", "lifecycle_manager")})

# ``make test-workspace`` (which .ci/run calls after ``make test``) runs these: three colcon builds and two
# graph runs, a minute of CPU, kept out of the suite's ten minutes
pytestmark = [pytest.mark.workspace,
              pytest.mark.skipif(not COLCON.is_file(), reason=f"colcon is not installed beside {sys.executable} "
                                                               "(pip install colcon-common-extensions)")]


def workspace(where: Path) -> Path:
    """``where/ws`` with the repository's tracked files (as a clone has them) under ``src/uavtrack``."""
    listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True).stdout
    source = where / "ws" / "src" / "uavtrack"
    for name in filter(None, listed.decode().split("\0")):
        origin, copy = ROOT / name, source / name
        if origin.is_symlink() or origin.is_file():
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(origin, copy, follow_symlinks=False)
    return where / "ws"


def colcon(ws: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    return subprocess.run([str(COLCON), "--log-base", str(ws / "log"), *args], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=timeout)


def sourced(ws: Path, command: str, env: dict | None = None, cwd: Path | None = None,
            timeout: float = 120) -> subprocess.CompletedProcess:
    """``command`` in bash after ``source install/setup.bash`` (the environment's Python first on PATH)."""
    env = dict(env or os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    script = f"source {ws / 'install' / 'setup.bash'} && {command}"
    return subprocess.run(["bash", "-c", script], env=env, cwd=cwd or ws, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    ws = workspace(tmp_path_factory.mktemp("colcon"))
    result = colcon(ws, "build")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"Summary: {len(PACKAGES)} packages finished" in result.stdout, result.stdout
    return ws


def test_colcon_sees_every_package_as_ament_python(tmp_path):
    ws = workspace(tmp_path)
    listed = colcon(ws, "list")
    assert listed.returncode == 0, listed.stderr
    rows = sorted(line.split("\t") for line in listed.stdout.splitlines())
    assert [(name, kind) for name, _path, kind in rows] == [(name, "(ros.ament_python)") for name in PACKAGES]
    assert set(PACKAGES) >= {"uavtrack_core", "uavtrack_msgs_py", "uavtrack_sim", "uavtrack_uav", "uavtrack_base",
                             "uavtrack_tools", "uavtrack_bringup"}


def test_the_install_space_has_what_ros2_run_and_ros2_launch_look_for(built):
    install = built / "install"
    for package in PACKAGES:
        assert (install / package / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
        assert (install / package / "share" / package / "package.xml").is_file()
    for package, executable in EXECUTABLES:
        path = install / package / "lib" / package / executable
        assert path.is_file() and os.access(path, os.X_OK), path
    share = install / "uavtrack_bringup" / "share" / "uavtrack_bringup"
    for name in ("launch/uavtrack.launch.py", "launch/uavtrack.launch.xml", "config/foxglove_layout.json"):
        assert (share / name).is_file(), name
    core = ROOT / "src" / "uavtrack_core" / "uavtrack_core" / "data" / "paper_scenario.yaml"
    assert (share / "params" / "paper_scenario.yaml").read_text() == core.read_text()


def test_each_executable_runs_the_module_the_graph_description_names(built):
    """The console scripts (``PACKAGE/lib/PACKAGE/EXECUTABLE``) are the modules run_system starts."""
    modules = {(p.package, p.executable): p.module for p in GRAPH_PROCESSES}
    for (package, executable), module in modules.items():
        entry_points = next((built / "install" / package / "lib").glob("python3*/site-packages/*/entry_points.txt"))
        assert f"{executable} = {module}:main" in entry_points.read_text(), (package, executable)


def test_the_ament_index_finds_the_bringup_files_and_python_the_install_space(built):
    probe = ("python -c \"import uavtrack_core, uavtrack_bringup.paths as p; "
             "from ament_index_python.packages import get_package_share_directory as share; "
             "print(uavtrack_core.__file__); print(p.scenario_file()); print(p.foxglove_layout()); "
             "print(share('uavtrack_core'))\"")
    result = sourced(built, probe, cwd=Path("/"))
    assert result.returncode == 0, result.stderr
    core_file, scenario, layout, core_share = result.stdout.split()
    install = built / "install"
    assert Path(core_file).is_relative_to(install / "uavtrack_core")
    assert Path(scenario) == install / "uavtrack_bringup" / "share" / "uavtrack_bringup" / "params" / "paper_scenario.yaml"
    assert Path(layout) == install / "uavtrack_bringup" / "share" / "uavtrack_bringup" / "config" / "foxglove_layout.json"
    assert Path(core_share) == install / "uavtrack_core" / "share" / "uavtrack_core"


def test_run_system_from_the_install_space_equals_the_checkouts_run(built, ros_env, tmp_path):
    """The installed orchestrator, started from another directory, and scripts/run_system.py: one seed, one
    result (the lockstep graph is deterministic)."""
    options = "--steps 25 --seed 4 --quiet --no-plots --no-record"
    run_system = built / "install" / "uavtrack_bringup" / "lib" / "uavtrack_bringup" / "run_system"
    installed = sourced(built, f"{run_system} {options} --domain-id {ros_env['ROS_DOMAIN_ID']} --out {tmp_path / 'a'}",
                        env=ros_env, cwd=tmp_path)
    assert installed.returncode == 0, installed.stdout + installed.stderr
    checkout = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_system.py"), *options.split(),
                               "--domain-id", ros_env["ROS_DOMAIN_ID"], "--out", str(tmp_path / "b")],
                              env=ros_env, capture_output=True, text=True, timeout=120)
    assert checkout.returncode == 0, checkout.stdout + checkout.stderr
    a, b = (json.loads((tmp_path / run / "summary.json").read_text()) for run in ("a", "b"))
    assert a["steps_completed"] == b["steps_completed"] == 25
    for key in ("position_rmse", "final_position_error", "nees_mean"):
        assert a[key] == b[key], key


def test_symlink_install_builds_and_links_the_sources(tmp_path):
    ws = workspace(tmp_path)
    result = colcon(ws, "build", "--symlink-install")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"Summary: {len(PACKAGES)} packages finished" in result.stdout, result.stdout
    launch = ws / "install" / "uavtrack_bringup" / "share" / "uavtrack_bringup" / "launch" / "uavtrack.launch.py"
    assert launch.is_symlink() and launch.resolve() == (ws / "src" / "uavtrack" / "src" / "uavtrack_bringup" / "launch"
                                                       / "uavtrack.launch.py").resolve()
    probe = sourced(ws, "python -c 'import uavtrack_core; print(uavtrack_core.__file__)'", cwd=Path("/"))
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()).resolve().is_relative_to((ws / "src").resolve())


def test_colcon_test_runs_the_cores_tests(built):
    result = colcon(built, "test", "--packages-select", "uavtrack_core", "--event-handlers", "console_direct+",
                    "--pytest-args", "-q", "-p", "no:cacheprovider", "-k", "derivative or gating", timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert " passed" in result.stdout and "error" not in result.stdout.lower().split("passed")[-1], result.stdout[-2000:]
    summary = colcon(built, "test-result", "--all")
    assert summary.returncode == 0, summary.stdout + summary.stderr


def test_the_xml_launch_file_declares_and_passes_the_python_files_arguments():
    launch = ROOT / "src" / "uavtrack_bringup" / "launch"
    tree = ET.parse(launch / "uavtrack.launch.xml").getroot()
    declared = [(arg.get("name"), arg.get("default")) for arg in tree.findall("arg")]
    assert declared == [(name, default) for name, default, _text in ARGUMENTS]
    (include,) = tree.findall("include")
    assert include.get("file") == "$(find-pkg-share uavtrack_bringup)/launch/uavtrack.launch.py"
    assert [(a.get("name"), a.get("value")) for a in include.findall("arg")] == [
        (name, f"$(var {name})") for name, _default, _text in ARGUMENTS]
