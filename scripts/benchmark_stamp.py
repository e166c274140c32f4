"""The stamp every benchmark puts in its JSON: which script, the command, the commit, the date and the machine.

A figure means little without where and when it was measured; ``scripts/performance_pages.py`` prints
this stamp above each benchmark's table, so a page always says what its numbers came from. The scripts
run as ``python scripts/X.py``, which puts ``scripts/`` on ``sys.path``: ``from benchmark_stamp import stamp``.
"""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    """``git args`` in the repository, its stripped output; None if git or the repository is absent."""
    try:
        done = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def commit() -> str:
    """HEAD's hash, with ``+dirty`` when the working tree differs from it (the figures may not be HEAD's)."""
    head = _git("rev-parse", "HEAD")
    if head is None:
        return "unknown"
    return head + ("+dirty" if _git("status", "--porcelain", "--untracked-files=no") else "")


def _proc_field(path: str, key: str) -> str | None:
    """The value of the first ``key: value`` line of a /proc file (None off Linux or if absent)."""
    try:
        with open(path) as handle:
            for line in handle:
                name, _, value = line.partition(":")
                if name.strip() == key:
                    return value.strip()
    except OSError:
        return None
    return None


def machine() -> dict:
    """CPU model, cores, memory, Python and platform: what a figure depends on besides the code."""
    memory_kb = _proc_field("/proc/meminfo", "MemTotal")
    return {
        "cpu": _proc_field("/proc/cpuinfo", "model name") or platform.processor() or "unknown",
        "cores": os.cpu_count(),
        "memory_gib": round(int(memory_kb.split()[0]) / 2**20, 1) if memory_kb else None,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def command(argv: list[str] | None = None) -> str:
    """The command line as run, the script's path relative to the repository (so it reruns from its root)."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve()
    if script.is_relative_to(ROOT):
        argv[0] = str(script.relative_to(ROOT))
    return shlex.join(argv)


def stamp(argv: list[str] | None = None) -> dict:
    """The ``"stamp"`` object of a benchmark's JSON, taken now (when its figures are written)."""
    argv = sys.argv if argv is None else argv
    return {
        "benchmark": Path(argv[0]).stem,
        "command": command(argv),
        "commit": commit(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine(),
    }


def stamped(document: dict, argv: list[str] | None = None) -> dict:
    """``document`` with its stamp first (its own keys unchanged), ready to write as the benchmark's JSON."""
    return {"stamp": stamp(argv), **{k: v for k, v in document.items() if k != "stamp"}}


def publish(document: dict, path=None, argv: list[str] | None = None) -> dict:
    """The benchmark's ending: ``document`` stamped, its figures printed, and written to ``path`` (atomically)
    if given; the stamped document."""
    import json

    from uavtrack_core.files import write_json_atomic

    document = stamped(document, argv)
    print(json.dumps({k: v for k, v in document.items() if k != "stamp"}, indent=2))
    if path:
        write_json_atomic(path, document)
    return document
