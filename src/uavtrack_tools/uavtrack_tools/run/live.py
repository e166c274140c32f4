"""``run_system.py --live [PORT]``: a Foxglove live view of the run.

A recorded run serves it from the orchestrator, fed by the recorder's subscriptions (``recorder_view``:
no second reader of every topic, which slowed the lockstep loop). A run with ``--no-record`` has no
such subscriptions, and starts ``uavtrack live`` as one more child process instead (its log in
logs/live.log), stopped with the nodes. Either way a run never waits for a viewer.
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

from uavtrack_tools.argtypes import port_number
from uavtrack_tools.live.recorder_view import RecorderLiveView
from uavtrack_tools.live.server import DEFAULT_PORT, LIVE_PURPOSE
from uavtrack_tools.ros.session import session_node_name
from uavtrack_tools.run.processes import Child

HOST = "127.0.0.1"


def add_live_option(parser) -> None:
    parser.add_argument("--live", nargs="?", type=port_number, const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"serve every topic to Foxglove on ws://localhost:PORT while the run goes on "
                             f"(default port {DEFAULT_PORT}; the server's log is logs/live.log)")


def port_taken(port: int, host: str = HOST) -> str | None:
    """Why ``port`` cannot be served on (None: it is free now)."""
    if port == 0:
        return "--live needs a port number in [1, 65535] (viewers must know where to connect)"
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except OSError as error:
            return f"--live: port {port} on {host} cannot be used ({error.strerror})"
    return None


def live_node_name(pid: int) -> str:
    """The node name of the ``uavtrack live`` process ``pid`` (the orchestrator waits for its subscriptions)."""
    return session_node_name(LIVE_PURPOSE, pid, hidden=False)


def live_child(run_dir: Path, port: int) -> Child:
    """The ``uavtrack live`` process of a run: sim time from ``/clock``, log in ``logs/live.log``."""
    argv = [sys.executable, "-m", "uavtrack_tools.cli", "live", "--host", HOST, "--port", str(port),
            "--use-sim-time"]
    return Child("live", argv, run_dir / "logs" / "live.log")


def recorder_view(port: int, recorder):
    """The in-process live view of a recorded run (attach before ``recorder.start()``)."""
    return RecorderLiveView(recorder, HOST, port)


def live_summary(live, port: int) -> dict:
    """summary.json's ``live``: where it served, and (a child process) its pid and exit code, or
    (in the orchestrator) the messages forwarded per topic."""
    if isinstance(live, Child):
        return {"url": f"ws://localhost:{port}", "process": "own", "pid": live.pid, "exit_code": live.poll(),
                "killed": live.killed, "log": "logs/live.log"}
    return {"url": f"ws://localhost:{port}", "process": "orchestrator",
            "forwarded": dict(sorted(live.forwarder.forwarded.items()))}
