"""uavtrack_uav: an ament_python package (``colcon build``); the repository's pyproject.toml installs
the same sources for ``pip install -e .``."""

from setuptools import find_packages, setup

PACKAGE = "uavtrack_uav"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="uavtrack maintainers",
    maintainer_email="maintainers@uavtrack.org",
    description="The uavtrack UAV node (one per UAV, namespace /uavN): flies its commanded heading under the turn limit and reports its noisy bistatic delay and Doppler; fleet processes that host many UAV nodes.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": ["uav = uavtrack_uav.node:main", "fleet = uavtrack_uav.fleet:main",
                                      "member = uavtrack_uav.member:main"]},
)
