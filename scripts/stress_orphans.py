#!/usr/bin/env python3
"""What outlives a killed orchestrator (figures, not assertions).

    stress_orphans.py [--tries 20] [--signals KILL HUP] [--steps 100000] [--json OUT]

Each try starts ``run_system.py`` (the paper's scenario, lockstep), waits until its run has begun (its
four node processes exist and its bag has grown past 64 KiB), notes every process the orchestrator
started (its children, found by their parent pid in /proc), sends the signal to
the orchestrator alone, waits 2 s and counts those still alive. Afterwards it counts this user's Fast
DDS files in /dev/shm whose lock nobody holds, runs one short ``run_system`` and counts them again: the
next run removes what the dead ones left. Whatever is left is killed before the next try.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uavtrack_tools.ros.procfs import live_children, process_stat
from uavtrack_tools.ros.shm import STALE_AFTER_S, fastdds_files

ROOT = Path(__file__).resolve().parents[1]

#: seconds after the signal at which the survivors are counted (the goal: none)
GRACE_S = 2.0


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, does not)."""
    stat = process_stat(pid)
    return stat is not None and stat.state != "Z"


def running(run_dir: Path, orchestrator: subprocess.Popen, expected: int, timeout: float) -> list[int]:
    """Wait until the run has its ``expected`` children and has stepped (the base's log has a line past
    activation); their pids. RuntimeError if the orchestrator exits first or ``timeout`` passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if orchestrator.poll() is not None:
            raise RuntimeError(f"run_system exited with {orchestrator.returncode} before the run began")
        pids = live_children(orchestrator.pid)
        bag = list(run_dir.glob("bag/*.mcap"))
        if len(pids) >= expected and bag and bag[0].stat().st_size > 64 * 1024:
            return pids
        time.sleep(0.05)
    raise RuntimeError(f"the run did not begin within {timeout:g} s")


def zombie_segments() -> int:
    """This user's Fast DDS files that no live process holds."""
    import fcntl

    count = 0
    for path in fastdds_files():
        lock = path.with_name(path.name + "_el")
        try:
            if lock.stat().st_uid != os.getuid():
                continue
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(fd, fcntl.LOCK_UN)
            count += 1
        except OSError:
            pass
        finally:
            os.close(fd)
    return count


def one_try(tmp: Path, name: str, sig: signal.Signals, steps: int) -> dict:
    run_dir = tmp / name
    errors = tmp / f"{name}.stderr"
    with open(errors, "w") as stderr:
        orchestrator = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_system.py"), "--out",
                                         str(run_dir), "--quiet", "--no-plots", "--steps", str(steps)],
                                        stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
    try:
        pids = running(run_dir, orchestrator, 4, 120.0)
    except RuntimeError as exc:
        if orchestrator.poll() is None:
            os.killpg(orchestrator.pid, signal.SIGKILL)
        orchestrator.wait()
        last = (errors.read_text(errors="replace").strip().splitlines() or [""])[-1]
        return {"signal": sig.name, "error": f"{exc}: {last}"}
    os.kill(orchestrator.pid, sig)
    sent = time.monotonic()
    orchestrator_exit = None
    gone_s: dict[int, float] = {}
    while time.monotonic() - sent < GRACE_S:
        for pid in pids:
            if pid not in gone_s and not alive(pid):
                gone_s[pid] = time.monotonic() - sent
        if orchestrator_exit is None and orchestrator.poll() is not None:
            orchestrator_exit = orchestrator.returncode
        time.sleep(0.01)
    left = [pid for pid in pids if alive(pid)]
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    try:
        orchestrator_exit = orchestrator.wait(timeout=30)
    except subprocess.TimeoutExpired:
        orchestrator.kill()
        orchestrator_exit = orchestrator.wait()
    summary = run_dir / "summary.json"
    return {"signal": sig.name, "children": len(pids), "left_after_2s": len(left),
            "slowest_exit_s": max(gone_s.values()) if gone_s else None, "orchestrator_exit": orchestrator_exit,
            "summary_written": summary.exists()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tries", type=int, default=20, help="tries per signal")
    parser.add_argument("--signals", nargs="+", default=["KILL", "HUP"], help="signals sent to the orchestrator")
    parser.add_argument("--steps", type=int, default=100000, help="steps of each run (it is killed long before)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = parser.parse_args()
    document: dict = {"tries": args.tries, "grace_s": GRACE_S, "zombie_segments_before": zombie_segments(),
                      "results": {}}
    with tempfile.TemporaryDirectory(prefix="uavtrack-orphans-") as tmp:
        for name in args.signals:
            sig = signal.Signals[f"SIG{name}"]
            rows = []
            for k in range(args.tries):
                rows.append(one_try(Path(tmp), f"{name}_{k}", sig, args.steps))
                print(f"{sig.name} try {k + 1}: {rows[-1]}", file=sys.stderr, flush=True)
            document["results"][sig.name] = {
                "tries": rows, "tries_with_orphans": sum(1 for r in rows if r.get("left_after_2s", 1) > 0),
                "processes_left": sum(r.get("left_after_2s", 0) for r in rows),
                "errors": sum(1 for r in rows if "error" in r),
                "zombie_segments_after": zombie_segments()}
        time.sleep(STALE_AFTER_S)     # the next run removes only files older than this
        subprocess.run([sys.executable, str(ROOT / "scripts" / "run_system.py"), "--out", str(Path(tmp) / "next"),
                        "--quiet", "--no-plots", "--no-record", "--steps", "5"], capture_output=True, timeout=300)
        document["zombie_segments_after_next_run"] = zombie_segments()
    text = json.dumps(document, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
