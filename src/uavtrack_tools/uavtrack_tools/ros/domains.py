"""Claim a ROS_DOMAIN_ID no other uavtrack run or test on this machine is using.

A claim is an exclusive ``flock`` on ``$TMPDIR/uavtrack-domains/<id>.lock``; the
kernel drops it when the holder exits, however it exits, so a crashed run never
leaks its id.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

#: Domain ids 0..101 and 215..232 are the ones the default port mapping allows on Linux;
#: 0 is everybody's default, so claims start at 1.
CLAIMABLE = range(1, 101)
LOCK_DIR = Path(tempfile.gettempdir()) / "uavtrack-domains"


class DomainClaim:
    """An exclusive hold on one domain id; ``release()`` or process exit ends it."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self) -> "DomainClaim":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _try_lock(domain_id: int):
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    handle = open(LOCK_DIR / f"{domain_id}.lock", "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def claim_domain_id(preferred: int | None = None) -> DomainClaim:
    """Claim the first free id in CLAIMABLE, or take ``preferred`` as given.

    An explicit id is the caller's choice (as ROS_DOMAIN_ID is): it is held when
    free, so automatic claims avoid it, and used all the same when a parent (a
    test, a script) already holds it.
    """
    if preferred is not None:
        return DomainClaim(preferred, _try_lock(preferred))
    start = os.getpid() % len(CLAIMABLE)
    for offset in range(len(CLAIMABLE)):
        domain_id = CLAIMABLE[(start + offset) % len(CLAIMABLE)]
        handle = _try_lock(domain_id)
        if handle is not None:
            return DomainClaim(domain_id, handle)
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..100: too many uavtrack runs at once")


FASTDDS_PROFILE = Path(__file__).resolve().parent / "data" / "fastdds_profile.xml"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def with_discovery_profile(env: dict) -> dict:
    """``env`` using uavtrack's Fast DDS profile (more initial discovery announcements),
    unless it already names a profile of its own. Changes ``env`` in place and returns it."""
    if not any(env.get(name) for name in PROFILE_VARIABLES):
        for name in PROFILE_VARIABLES:
            env[name] = str(FASTDDS_PROFILE)
    return env


def isolated_environment(domain_id: int, base: dict | None = None) -> dict:
    """``base`` (default os.environ) with the run's domain id, localhost-only discovery and the
    discovery profile."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return with_discovery_profile(env)
