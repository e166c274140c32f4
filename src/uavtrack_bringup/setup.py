"""uavtrack_bringup: an ament_python package (``colcon build``); the repository's pyproject.toml installs
the same sources for ``pip install -e .``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "uavtrack_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"uavtrack_bringup": ["config/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py") + glob("launch/*.launch.xml")),
        (f"share/{PACKAGE}/params", glob("params/*.yaml")),
        (f"share/{PACKAGE}/config", glob("uavtrack_bringup/config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="uavtrack maintainers",
    maintainer_email="maintainers@uavtrack.org",
    description="Bringing up the uavtrack graph: launch files (Python and XML), the installed scenario params file, the Foxglove layout and the orchestrator run_system.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": ["run_system = uavtrack_tools.run.system:main"]},
)
