"""Starting the run's children: through the launcher prefix if there is one, and with --secure in the
port plan's stages, each stage after the first held at a start gate (a file its process waits for before
it creates its DDS participant: ``uavtrack_msgs_py.runtime.wait_for_start_gate``), so that their imports
(0.6 s of CPU each) overlap while their participants come up in order."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from uavtrack_msgs_py.runtime import START_AFTER_VARIABLE
from uavtrack_tools.ros.polling import POLL_PERIOD_S
from uavtrack_tools.run.processes import Child


class ChildStarter:
    """Starts children with the run's environment, through the ``launcher`` prefix if there is one
    (child -> argv prefix, e.g. ``ip netns exec HOST``: ``net.multihost``)."""

    def __init__(self, env: dict, launcher: Callable[[Child], list[str]] | None = None):
        self.env, self.launcher = env, launcher

    def start(self, child: Child) -> None:
        if self.launcher is not None:          # part of its command, a respawn's included
            child.argv = child.planned_argv = [*self.launcher(child), *child.argv]
        child.start(self.env)

    def start_in_stages(self, children: list[Child], stages: list[list[str]], gates: Path, deadline: float,
                        check_signals: Callable[[], None]) -> None:
        """Start every child at once, each stage after the first held at a gate of its own; open the next
        stage's gate once each of this stage's processes has logged (its participant exists, its first
        connection attempts made) or exited, or at ``deadline`` (monotonic). Deaths are the supervisor's."""
        by_name = {child.name: child for child in children}
        gates.mkdir(parents=True, exist_ok=True)
        for k, stage in enumerate(stages):
            for name in stage:
                if k > 0:
                    by_name[name].env[START_AFTER_VARIABLE] = str(gates / f"stage{k}")
                self.start(by_name[name])
        for k, stage in enumerate(stages):
            started = [by_name[name] for name in stage]
            while not all(c.has_logged() or not c.alive() for c in started) and time.monotonic() < deadline:
                check_signals()
                time.sleep(POLL_PERIOD_S)
            if k + 1 < len(stages):
                (gates / f"stage{k + 1}").touch()
