"""``run_system.py --live [PORT]``: the orchestrator starts ``uavtrack live`` as one more child process.

Its own process (a DDS participant of its own, like a node) so that forwarding never takes the
orchestrator's loop; it is stopped with the nodes. It is not part of the graph the run waits for: a run
never waits for a viewer, and a failing live server does not fail the run (its exit code is in
summary.json under ``live``).
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

from ..processes import Child
from .command import DEFAULT_PORT, port_number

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


def live_child(run_dir: Path, port: int) -> Child:
    """The ``uavtrack live`` process of a run: sim time from ``/clock``, log in ``logs/live.log``."""
    argv = [sys.executable, "-m", "uavtrack_tools.cli", "live", "--host", HOST, "--port", str(port),
            "--use-sim-time"]
    return Child("live", argv, run_dir / "logs" / "live.log")


def live_summary(child: Child, port: int) -> dict:
    return {"url": f"ws://localhost:{port}", "pid": child.pid, "exit_code": child.poll(), "killed": child.killed,
            "log": "logs/live.log"}
