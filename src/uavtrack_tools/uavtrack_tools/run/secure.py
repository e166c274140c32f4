"""The run's secure branch (``--secure``, ``--keystore``): each process's TLS profile, the start in the
port plan's stages, the check that TLS is the only transport, and the dead-link watch (``secure``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from uavtrack_tools.run.failures import RunFailed
from uavtrack_tools.run.processes import Child
from uavtrack_tools.run.startup import ChildStarter
from uavtrack_tools.secure.plan import ORCHESTRATOR, SecurePlan, plan_for_run
from uavtrack_tools.secure.verify import not_tcp_only
from uavtrack_tools.secure.watch import DeadLinkWatch


class SecureBranch:
    def __init__(self, plan: SecurePlan):
        self.plan = plan
        self.link_watch: DeadLinkWatch | None = None

    @classmethod
    def plan_run(cls, run_dir: Path, domain_id: int, children: list[Child], keystore: Path | None,
                 addresses: dict[str, str] | None = None) -> SecureBranch:
        """The checked plan (SecureSetupError on a bad keystore or a taken port); nothing written yet.
        ``addresses``: process name -> its host's address, when each is on a host of its own."""
        return cls(plan_for_run(run_dir, domain_id, [c.name for c in children], keystore, addresses))

    def write(self, children: list[Child], env: dict) -> None:
        """Keystore and profiles written; each child's variables and this process's (its recorder and
        monitor) in ``env``."""
        self.plan.write()
        for child in children:
            child.env.update(self.plan.env(child.name))
        env.update(self.plan.env(ORCHESTRATOR))

    def start(self, starter: ChildStarter, children: list[Child], run_dir: Path, deadline: float,
              check_signals: Callable[[], None], faultlog, log) -> None:
        """The children in the port plan's stages (``secure.plan.start_stages``); this process, a listener
        every other connects to, joins after them."""
        self.link_watch = DeadLinkWatch(self.plan, faultlog, log)
        starter.start_in_stages(children, self.plan.start_stages(), run_dir / "secure" / "start", deadline,
                                check_signals)

    def check_transport(self, children: list[Child]) -> None:
        """RunFailed unless TLS over TCP is every live process's only transport."""
        problems = not_tcp_only({ORCHESTRATOR: os.getpid(), **{c.name: c.pid for c in children if c.alive()}})
        if problems:
            raise RunFailed("the secure transport is not the only one: " + "; ".join(problems)
                            + " (a Fast DDS profile it could not parse? see the node logs)")

    def check_links(self, children: list[Child], done: int) -> None:
        """A UAV process holding a dead TCP link is stopped (the supervisor handles the death)."""
        if self.link_watch is not None:
            self.link_watch.check(children, done)

    def summary(self) -> dict:
        return self.plan.summary()
