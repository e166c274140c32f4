"""A child process that ends with the process that started it, however that one died.

A launcher (``run_system``, ``run_multihost``) names itself in ``UAVTRACK_PARENT_PID`` when it starts a
child. The child, first thing, asks Linux to send it SIGTERM when its parent dies
(``prctl(PR_SET_PDEATHSIG)``), then checks that its parent is still that launcher: one that died before
the request was made is not watched by it, so the child exits at once. SIGTERM, not SIGKILL: a node
shuts down cleanly on it and removes its Fast DDS shared-memory segments. The variable is removed from
the environment, so a process the child starts in turn is not bound to it. A node started by hand
(no variable) is not affected.

The death signal follows the *thread* that forked the child, not the process: a launcher starts its
children from its main thread.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

#: the pid of the process that started this one, which this one must not outlive
PARENT_VARIABLE = "UAVTRACK_PARENT_PID"
#: ``<linux/prctl.h>``
PR_SET_PDEATHSIG = 1


def child_environment(env: dict, parent_pid: int | None = None) -> dict:
    """``env`` for a child that must end with this process (``parent_pid``, default this one)."""
    return {**env, PARENT_VARIABLE: str(os.getpid() if parent_pid is None else parent_pid)}


def die_with_parent(environ=os.environ, death_signal: int = signal.SIGTERM) -> int | None:
    """Bind this process to the launcher ``UAVTRACK_PARENT_PID`` names: ``death_signal`` when it dies.
    Returns that pid (None when unset: started by hand). Exits with code 1 if the launcher is already
    gone; raises OSError if the kernel refuses the request, ValueError on a variable that is not a pid."""
    value = environ.pop(PARENT_VARIABLE, None)
    if value is None or not value.strip():
        return None
    if not value.strip().isdigit():
        raise ValueError(f"{PARENT_VARIABLE} must be a process id, got {value!r}")
    parent = int(value)
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(death_signal), 0, 0, 0) != 0:
        error = ctypes.get_errno()
        raise OSError(error, f"prctl(PR_SET_PDEATHSIG): {os.strerror(error)}")
    if os.getppid() != parent:       # it died before the request: nobody will send the signal
        print(f"error: the process that started this one ({parent}) is gone", file=sys.stderr)
        raise SystemExit(1)
    return parent
