"""uavtrack_base: an ament_python package (``colcon build``); the repository's pyproject.toml installs
the same sources for ``pip install -e .``."""

from setuptools import find_packages, setup

PACKAGE = "uavtrack_base"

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
    description="The uavtrack base station node: the EKF on the target and the centralized heading controller that steers every UAV.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": ["base_station = uavtrack_base.node:main"]},
)
