"""Where the bringup's installed files are: the package's share directory when the ament index knows the
package (a colcon install space), else the Python package's own copy (``pip install -e .``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE = "uavtrack_bringup"


def share_directory() -> Path | None:
    """``get_package_share_directory('uavtrack_bringup')``, or None where the ament index does not list it."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (LookupError, OSError):       # not listed, or no AMENT_PREFIX_PATH at all
        return None


def scenario_file() -> Path:
    """The paper's scenario params file: ``share/uavtrack_bringup/params/paper_scenario.yaml``, or the core's."""
    share = share_directory()
    if share is not None and (share / "params" / "paper_scenario.yaml").is_file():
        return share / "params" / "paper_scenario.yaml"
    from uavtrack_core.scenario import DEFAULT_SCENARIO_FILE

    return DEFAULT_SCENARIO_FILE


def foxglove_layout() -> Path:
    """The Foxglove layout of the graph's topics: ``share/uavtrack_bringup/config/foxglove_layout.json``, or
    the Python package's."""
    share = share_directory()
    if share is not None and (share / "config" / "foxglove_layout.json").is_file():
        return share / "config" / "foxglove_layout.json"
    return Path(str(resources.files(PACKAGE) / "config" / "foxglove_layout.json"))
