"""uavtrack_core: an ament_python package (``colcon build``); the repository's pyproject.toml installs
the same sources for ``pip install -e .``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "uavtrack_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"uavtrack_core": ["data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/params", glob("uavtrack_core/data/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="uavtrack maintainers",
    maintainer_email="maintainers@uavtrack.org",
    description="The ROS-free numerical core of uavtrack: target and UAV models, the bistatic measurement, EKF, controllers, scenario, offline simulation, Monte-Carlo, metrics and plots (Zhan, Casbeer and Swindlehurst, 2005).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": []},
)
