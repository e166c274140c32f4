"""The orchestrator's teardown under a deadline (``run.observer.within``): a call stuck in the middleware
(a dead process's shared-memory port left locked) must not hold the run's exit; one that returns or
raises in time behaves as a plain call."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from uavtrack_tools.run.observer import within


def test_a_call_that_returns_in_time_is_a_plain_call():
    done = []
    assert within(5.0, lambda: done.append(1)) and done == [1]


def test_a_call_that_raises_in_time_raises_here():
    def fail():
        raise RuntimeError("rcl: subscription pointer is invalid")
    with pytest.raises(RuntimeError, match="pointer is invalid"):
        within(5.0, fail)


def test_a_stuck_call_is_left_behind_at_the_deadline():
    release = threading.Event()
    started = time.monotonic()
    assert within(0.3, release.wait) is False
    assert time.monotonic() - started < 5.0
    release.set()


def test_exit_if_stuck_exits_with_the_code_though_a_thread_is_stuck():
    """A process whose teardown is stuck exits with its run's code at once, its output flushed."""
    program = """
import threading, sys
from uavtrack_tools.run.system import exit_if_stuck
class Run: teardown_hung = True
threading.Thread(target=threading.Event().wait).start()       # not a daemon: it would hold a normal exit
print("summary written")
exit_if_stuck(Run(), 3)
"""
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3 and done.stdout.strip() == "summary written", done
