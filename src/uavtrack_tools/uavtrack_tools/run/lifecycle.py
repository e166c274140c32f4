"""The run's lifecycle manager (Nav2's ``lifecycle_manager`` is the model): every node of the graph is a
managed node, brought up and down through its ``change_state`` service.

Start-up: every node configured at once; once the graph has matched, activated in dependency order
(``ACTIVATION_ORDER``: the world, then the UAVs, then the base that starts the run). End of the run:
deactivate, cleanup and shutdown, in the reverse order. Each transition of each node is timed
(summary.json ``lifecycle``). A transition that fails or is refused names the node, the transition and
the node's reason: the ``TRANSITION failed: REASON`` line of its log (``uavtrack_msgs_py.lifecycle``).
Transitions are requested asynchronously and their answers taken as the run's poll comes round.

A request that goes unanswered for ``RETRY_S`` is checked with ``get_state``: a service request sent
just as discovery completes can be lost (the server's volatile reader had not matched the client's
writer yet), and so can its answer. A node already in the transition's goal state has made it; one
that is not is asked again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_tools.run.failures import RunFailed
from uavtrack_tools.run.layout import managed_node_names
from uavtrack_tools.run.processes import Child

#: activation groups, each after the one before is active: the world, the UAVs, the base
ACTIVATION_ORDER = ("sim", "uav", "base_station")
#: the primary state each transition ends in
GOAL_STATE = {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured",
              "shutdown": "finalized"}
#: seconds without an answer before a request is checked (``get_state``) and, if need be, sent again
RETRY_S = 1.0


@dataclass
class ExternalNode:
    """A managed node this process did not start (a launch file's): taken as alive, never restarted; its
    reasons are in its own log."""

    name: str
    pid: int | None = None
    restarts: int = 0
    log_path: Path | None = None

    def alive(self) -> bool:
        return True


def managed_nodes(child: Child | ExternalNode) -> list[str]:
    """The fully qualified names of the managed nodes a child process hosts (an external node: itself)."""
    if isinstance(child, ExternalNode):
        return [child.name]
    return managed_node_names(child.name, child.uavs)


def is_graph_node(name: str) -> bool:
    """Whether ``name`` is a managed node of the graph, one of an ``ACTIVATION_ORDER`` group."""
    return name in ("/sim", "/base_station") or (name.endswith("/uav") and name.count("/") == 2)


def logger_name(node: str) -> str:
    """rclpy's logger name of a node (``/uav1/uav`` -> ``uav1.uav``)."""
    return node.strip("/").replace("/", ".")


def failure_reason(child: Child, node: str, transition: str) -> str:
    """The reason ``node`` logged for its failed ``transition`` (the last such line of its child's log)."""
    marker = f"[{logger_name(node)}]: {transition} failed: "
    if child.log_path is None:
        return "see the node's log"
    try:
        lines = child.log_path.read_text(errors="replace").splitlines()
    except OSError:
        lines = []
    reasons = [line.split(marker, 1)[1] for line in lines if marker in line]
    return reasons[-1] if reasons else "the node gave no reason (see its log)"


@dataclass
class Request:
    """One transition asked of one node: when first and last, the service call's future, and the
    ``get_state`` check of an unanswered one."""

    node: str
    transition: str
    future: object
    first_sent: float = field(default_factory=time.monotonic)
    sent: float = field(default_factory=time.monotonic)
    check: object | None = None
    check_sent: float = 0.0
    attempts: int = 1
    refused: bool = False           # a resend was refused: the check decides between done and failed
    pid: int | None = None          # the process asked: a restarted one brings itself up instead


class LifecycleManager:
    """Transitions of the nodes of ``children`` over their lifecycle services, from ``node`` (this
    process's, polled)."""

    def __init__(self, node, children: list[Child]):
        from lifecycle_msgs.srv import ChangeState, GetState

        self.owner = {name: child for child in children for name in managed_nodes(child)}
        self.clients = {name: node.create_client(ChangeState, f"{name}/change_state") for name in self.owner}
        self.state_clients = {name: node.create_client(GetState, f"{name}/get_state") for name in self.owner}
        self.pending: list[Request] = []
        self.timings: dict[str, dict[str, float]] = {}     # transition -> node -> seconds
        self.failed: list[str] = []

    def group(self, kind: str) -> list[str]:
        """The nodes of one activation group whose process is alive and has not been restarted (a
        restarted process brings its nodes up itself: ``autostart``)."""
        return [name for name, child in self.owner.items()
                if child.alive() and child.restarts == 0
                and (name.endswith("/uav") if kind == "uav" else name == f"/{kind}")]

    def nodes(self) -> list[str]:
        return [name for kind in ACTIVATION_ORDER for name in self.group(kind)]

    def unready(self) -> list[str]:
        """The managed nodes whose ``change_state`` service is not yet seen."""
        return [name for name in self.nodes() if not self.clients[name].service_is_ready()]

    def _send(self, name: str, transition: str):
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request()
        request.transition.label = transition
        return self.clients[name].call_async(request)

    def request(self, names: list[str], transition: str) -> None:
        """Ask each of ``names`` for ``transition`` (by label: ``configure``, ``activate``, ...)."""
        for name in names:
            self.pending.append(Request(name, transition, self._send(name, transition), pid=self.owner[name].pid))

    def settled(self) -> bool:
        """Whether every request has been answered (those of dead processes are dropped); the answers
        timed. A refusal is recorded in ``failed`` (``raise_failures`` turns it into RunFailed)."""
        self.pending = [r for r in self.pending if self.asked_still_runs(r) and not self._answered(r)]
        return not self.pending

    def asked_still_runs(self, r: Request) -> bool:
        owner = self.owner[r.node]
        return owner.alive() and owner.pid == r.pid

    def _answered(self, r: Request) -> bool:
        """Whether ``r`` has its answer (recorded), checking and resending an unanswered one."""
        now = time.monotonic()
        if r.future is not None and r.future.done():
            response = r.future.result()
            if response is not None and response.success:
                return self._record(r, now)
            if r.attempts == 1:             # refused at the first asking: the node's own answer
                return self._refusal(r, now)
            r.future, r.refused = None, True   # refused after a resend: made before, or refused for good?
        if r.check is not None and r.check.done():
            state = r.check.result()
            r.check = None
            if state is not None and state.current_state.label == GOAL_STATE[r.transition]:
                return self._record(r, now)   # it made the transition; its answer was lost
            if r.refused:
                return self._refusal(r, now)
            r.future, r.sent, r.attempts = self._send(r.node, r.transition), now, r.attempts + 1
        elif (r.future is None or now - r.sent > RETRY_S) and (r.check is None or now - r.check_sent > RETRY_S):
            from lifecycle_msgs.srv import GetState

            r.check, r.check_sent = self.state_clients[r.node].call_async(GetState.Request()), now
        return False

    def _refusal(self, r: Request, now: float) -> bool:
        self.failed.append(f"{r.node}: {r.transition} failed: "
                           f"{failure_reason(self.owner[r.node], r.node, r.transition)}")
        return self._record(r, now)

    def _record(self, r: Request, now: float) -> bool:
        self.timings.setdefault(r.transition, {})[r.node] = now - r.first_sent
        return True

    def raise_failures(self) -> None:
        if self.failed:
            raise RunFailed("lifecycle: " + "; ".join(self.failed), self.failed[0].split(":")[0])

    def describe_pending(self) -> str:
        """What start-up waits for, for the time-out's reason."""
        waiting = [f"{r.node} ({r.transition})" for r in self.pending]
        return f"lifecycle transitions not answered: {', '.join(waiting)}" if waiting else ""

    def summary(self) -> dict:
        """summary.json's ``lifecycle``: seconds per transition per node, and the slowest of each."""
        return {transition: {"nodes": dict(sorted(times.items())), "max_s": max(times.values())}
                for transition, times in self.timings.items()}


class StartUp:
    """The start-up sequence as a state machine the run's poll advances (``advance``): wait for the
    lifecycle services, configure every node, wait for the graph to match (``graph_ready``), then
    activate group by group. ``running`` once the base is active."""

    def __init__(self, manager: LifecycleManager):
        self.manager = manager
        self.phase = "services"
        self.groups = list(ACTIVATION_ORDER)

    @property
    def running(self) -> bool:
        return self.phase == "running"

    @property
    def configured(self) -> bool:
        """Every node has been configured: their parameters are declared and can be set."""
        return self.phase not in ("services", "configuring")

    def advance(self, graph_ready, on_matched, mark) -> None:
        """One step of the sequence, as far as it can go now. ``graph_ready()``: every publisher has
        matched this process's subscriptions (after configure: the nodes' publishers exist);
        ``on_matched()``: what to do then, before the first activation; ``mark(name)``: a timing."""
        m = self.manager
        if self.phase == "services" and not m.unready():
            m.request(m.nodes(), "configure")
            self.phase = "configuring"
        if self.phase == "configuring" and m.settled():
            m.raise_failures()
            mark("configured_s")
            self.phase = "matching"
        if self.phase == "matching" and graph_ready():
            on_matched()
            self.phase = "activating"
            m.request(m.group(self.groups.pop(0)), "activate")
        while self.phase == "activating" and m.settled():
            m.raise_failures()
            if not self.groups:
                mark("activated_s")
                self.phase = "running"
                break
            m.request(m.group(self.groups.pop(0)), "activate")

    def waiting_for(self) -> str:
        if self.phase == "services":
            return f"lifecycle services not seen: {', '.join(self.manager.unready())}"
        return self.manager.describe_pending()


def shut_down(manager: LifecycleManager, poll, timeout_s: float, log) -> None:
    """End of the run: deactivate, cleanup and shutdown every live managed node (the base first), each
    round answered or ``timeout_s`` passed; a refusal or a silence is logged, not fatal (the run is over)."""
    order = [name for kind in reversed(ACTIVATION_ORDER) for name in manager.group(kind)]
    for transition in ("deactivate", "cleanup", "shutdown"):
        live = [name for name in order if manager.owner[name].alive()]
        manager.request(live, transition)
        deadline = time.monotonic() + timeout_s
        while not manager.settled() and time.monotonic() < deadline:
            poll()
        if manager.pending:
            log(f"run_system: warning: lifecycle {transition} not answered within {timeout_s:g} s by "
                f"{', '.join(r.node for r in manager.pending)}")
            manager.pending = []
        if manager.failed:
            log("run_system: warning: " + "; ".join(manager.failed))
            manager.failed = []
