"""Shared fixtures. Every test that starts ROS nodes takes ``ros_env``: its own
ROS_DOMAIN_ID (claimed machine-wide, see uavtrack_tools.ros.domains) and
localhost-only discovery, applied to this process too for in-process nodes."""

from __future__ import annotations

import pytest

from uavtrack_tools.ros.domains import PROFILE_VARIABLES, claim_domain_id, isolated_environment


@pytest.fixture
def ros_env(monkeypatch):
    claim = claim_domain_id()
    env = isolated_environment(claim.domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    monkeypatch.setenv("ROS_DOMAIN_ID", env["ROS_DOMAIN_ID"])
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for name in PROFILE_VARIABLES:
        if name in env:
            monkeypatch.setenv(name, env[name])
    try:
        yield env
    finally:
        claim.release()
