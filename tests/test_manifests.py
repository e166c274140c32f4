"""Each package's ``package.xml`` declares what its modules import (by rosdep key, or in its comment of
imports that have no key) and nothing of the repository that its layer may not import; and the cycle
check of ``make lint`` finds a cycle between the modules of one room."""

from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(manifest.parent.name for manifest in (ROOT / "src").glob("*/package.xml"))
#: import name -> rosdep key, where they differ
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "cryptography": "python3-cryptography",
               "mcap": "mcap-ros2-support", "mcap_ros2": "mcap-ros2-support", "launch": "launch",
               "launch_ros": "launch_ros"}
#: import name -> its name in a package.xml's comment of dependencies with no rosdep key
UNKEYED = {"lz4": "lz4", "zstandard": "zstandard", "foxglove": "foxglove-sdk", "dask": "dask[distributed]",
           "distributed": "dask[distributed]", "pyarrow": "pyarrow"}
#: imports the environment provides with rclpy itself (ament_index_python is rclpy's dependency)
WITH_RCLPY = {"ament_index_python", "rpyutils"}


def imported_names(package: str) -> set[str]:
    """The top-level names every module of the package (and its launch files) imports, at any level."""
    names = set()
    base = ROOT / "src" / package
    for path in [*(base / package).rglob("*.py"), *(base / "launch").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {package, "__future__"}


def manifest(package: str) -> tuple[set[str], str]:
    """The exec_depend keys of a package.xml, and its text (for the comment of unkeyed dependencies)."""
    path = ROOT / "src" / package / "package.xml"
    root = ET.parse(path).getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.find("export/build_type").text == "ament_python"
    return {e.text for e in root.findall("exec_depend")}, path.read_text()


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_every_import(package):
    declared, text = manifest(package)
    missing = []
    for name in sorted(imported_names(package) - WITH_RCLPY):
        if name in UNKEYED:
            if UNKEYED[name] not in text.split("no rosdep key", 1)[-1]:
                missing.append(f"{name} (no rosdep key: name it in the comment)")
        elif ROSDEP_KEYS.get(name, name) not in declared:
            missing.append(f"{name} (key {ROSDEP_KEYS.get(name, name)})")
    assert not missing, f"{package}/package.xml lacks: {', '.join(missing)}"


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_no_repository_package_it_does_not_import(package):
    declared, _text = manifest(package)
    ours = {name for name in declared if name.startswith("uavtrack_")}
    imported = imported_names(package)
    if package == "uavtrack_bringup":       # it installs the nodes' executables it launches
        imported |= {"uavtrack_sim", "uavtrack_uav", "uavtrack_base"}
    assert ours <= imported, f"{package}/package.xml declares {sorted(ours - imported)} without importing them"


def test_the_cycle_check_names_a_cycle_inside_a_room(tmp_path):
    room = tmp_path / "cyclic_pkg" / "room"
    room.mkdir(parents=True)
    (tmp_path / "cyclic_pkg" / "__init__.py").write_text("")
    (room / "__init__.py").write_text("")
    (room / "a.py").write_text("from cyclic_pkg.room import b\n")
    (room / "b.py").write_text("def f():\n    from cyclic_pkg.room import a\n    return a\n")
    (room / "c.py").write_text("from cyclic_pkg.room import a\n")
    script = ROOT / "scripts" / "check_import_cycles.py"
    env = {"PYTHONPATH": str(tmp_path), "PATH": ""}
    found = subprocess.run([sys.executable, str(script), "cyclic_pkg"], capture_output=True, text=True, env=env)
    assert found.returncode == 1, found.stdout + found.stderr
    assert found.stdout.strip() == "import cycle in cyclic_pkg.room: cyclic_pkg.room.a <-> cyclic_pkg.room.b"
    (room / "b.py").write_text("def f():\n    return 1\n")
    clean = subprocess.run([sys.executable, str(script), "cyclic_pkg"], capture_output=True, text=True, env=env)
    assert clean.returncode == 0, clean.stdout + clean.stderr
