"""A secure run's watch on its TCP links: a UAV process holding a dead one is stopped like a UAV that died.

A process started while its listeners are already up (a respawned UAV process; ``plan.start_stages``
keeps this from happening at start-up) can meet Fast DDS's dead-link race; the link then stays
open and silent for good, and that UAV would never rejoin. A link to a listener silent both ways for
``silent_s`` (a live one carries traffic every second at least) gets its process SIGKILLed and recorded
(fault ``dead_link``); the supervisor then handles the death as any other: the process is restarted
with ``--respawn``, else its UAVs are dropped. A link the network has cut (its data waiting
unacknowledged) is left alone: the process rejoins when the link returns. Linux only; a process on
another host of the multi-host harness is looked at in its own network namespace (``links``).
"""

from __future__ import annotations

import signal
import time

from uavtrack_tools.secure.links import established_tcp_links, namespace_of, silent_links

#: longer than any silence a live link shows: Fast DDS itself blocks a process's TCP I/O thread for 5 s
#: after a failed TLS handshake (TCPChannelResourceSecure::connect), and a 5 s threshold stopped a UAV
#: process in 1 of 12 stress runs (scripts/stress_secure.py) where 107 runs before the watch existed had
#: shown no dead link: most likely a live link it took for dead (not investigated further)
SILENT_S = 10.0
CHECK_PERIOD_S = 1.0


class DeadLinkWatch:
    def __init__(self, plan, faultlog, log, silent_s: float = SILENT_S, period_s: float = CHECK_PERIOD_S):
        self.listeners = {e.port: e.name for e in plan.endpoints if e.port is not None}
        self.connectors = {e.name for e in plan.endpoints if e.port is None}
        self.faultlog, self.log = faultlog, log
        self.silent_s, self.period_s = silent_s, period_s
        self.next_check = 0.0

    def check(self, children, done: int) -> None:
        now = time.monotonic()
        if now < self.next_check:
            return
        self.next_check = now + self.period_s
        watched = [c for c in children if c.name in self.connectors and c.alive() and now - c.started_at >= self.silent_s]
        if not watched:
            return
        by_namespace: dict[int, list] = {}
        for child in watched:
            try:
                by_namespace.setdefault(namespace_of(child.pid), []).append(child)
            except OSError:                  # it has just exited: the supervisor's
                pass
        for group in by_namespace.values():
            try:
                links = established_tcp_links(group[0].pid)
            except OSError:                  # no sock_diag there: nothing to watch with
                continue
            for child in group:
                self.stop_if_dead(child, links, done)

    def stop_if_dead(self, child, links, done: int) -> None:
        """SIGKILL ``child`` and record it if one of its links to a listener is dead."""
        dead = silent_links(child.pid, set(self.listeners), self.silent_s, links)
        if dead:
            peer = self.listeners[dead[0].remote[1]]
            detail = f"its TCP link to {peer} silent for {dead[0].idle_s:.1f} s (a dead link, see secure.watch)"
            child.signal(signal.SIGKILL)
            self.faultlog.add(max(done, 0), "dead_link", child.name, f"SIGKILL: {detail}", pid=child.pid)
            self.log(f"run_system: {child.name} (pid {child.pid}): {detail}; stopped")
