"""How a run stops early: ``RunFailed`` (exit 1) and ``Interrupted`` (a signal: exit 130)."""

from __future__ import annotations


class Interrupted(Exception):
    """A SIGINT or SIGTERM came: the run stops (exit 130)."""


class RunFailed(RuntimeError):
    """The run cannot go on (a fatal node death, a stall, a start-up timeout): exit 1."""

    def __init__(self, reason: str, node: str | None = None):
        super().__init__(reason)
        self.node = node
