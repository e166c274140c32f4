"""uavtrack_tools: an ament_python package (``colcon build``); the repository's pyproject.toml installs
the same sources for ``pip install -e .``."""

from setuptools import find_packages, setup

PACKAGE = "uavtrack_tools"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"uavtrack_tools.ros": ["data/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="uavtrack maintainers",
    maintainer_email="maintainers@uavtrack.org",
    description="Everything around the uavtrack graph: the uavtrack command (ros2cli-style verbs), the orchestrator's library, the lifecycle manager node, bags in rosbag2's MCAP layout, the Foxglove bridge, secure and multi-host runs, Monte-Carlo studies on Dask.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": ["uavtrack = uavtrack_tools.cli:main", "lifecycle_manager = uavtrack_tools.run.lifecycle_node:main"]},
)
