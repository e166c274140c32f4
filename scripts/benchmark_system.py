#!/usr/bin/env python3
"""System benchmark: the ROS 2 graph end to end (figures, not assertions).

1. The 900-step paper scenario in lockstep, N=2: wall time from command start to
   summary (goal <= 10 s), and steps/s of the loop (from the bag's publication
   times of /target/estimate).
2. Realtime at dt = 0.1 s (dt = 1 s at rate 10): latency from a measurement's
   publication to the base's command for the next step, p50 and p99 (goal p99
   <= 10 ms), from the DDS source timestamps in the bag.
3. N=8 lockstep steps/s.
4. Peak memory of all processes of the lockstep run together (sum of RSS over
   the process tree, sampled every 50 ms; the peak of that sum).

Usage: scripts/benchmark_system.py [--json OUT] [--steps 900] [--realtime-steps 300]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from uavtrack_core.files import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]
RUN_SYSTEM = ROOT / "scripts" / "run_system.py"


def process_tree_rss(root_pid: int) -> int:
    """Sum of resident set sizes (bytes) of ``root_pid`` and all its descendants."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as handle:
                fields = handle.read().rsplit(")", 1)[1].split()
            ppid, pages = int(fields[1]), int(fields[21])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry))
        rss[int(entry)] = pages * os.sysconf("SC_PAGE_SIZE")
    total, stack = 0, [root_pid]
    while stack:
        pid = stack.pop()
        total += rss.get(pid, 0)
        stack.extend(children.get(pid, []))
    return total


def run_system(args: list[str], out: Path) -> dict:
    """Run the orchestrator; return its summary plus command wall time and peak tree RSS."""
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, str(RUN_SYSTEM), *args, "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak = [0]

    def sample():
        while proc.poll() is None:
            peak[0] = max(peak[0], process_tree_rss(proc.pid))
            time.sleep(0.05)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    output, _ = proc.communicate()
    wall = time.monotonic() - started
    sampler.join()
    if proc.returncode != 0:
        raise SystemExit(f"run_system {' '.join(args)} failed ({proc.returncode}):\n{output}")
    summary = json.loads((out / "summary.json").read_text())
    summary["command_wall_s"] = wall
    summary["peak_rss_mb"] = peak[0] / 2**20
    return summary


def publish_times(bag: Path, topic_prefix: str) -> dict[str, dict[int, int]]:
    """topic -> step -> DDS source (publication) time in ns, for topics starting with ``topic_prefix``."""
    from uavtrack_msgs_py.stamps import stamp_step
    from uavtrack_tools.bag import read_bag

    times: dict[str, dict[int, int]] = {}
    for m in read_bag(bag):
        if m.topic.startswith(topic_prefix) or m.topic.endswith(topic_prefix):
            stamp = m.message.header.stamp
            times.setdefault(m.topic, {})[stamp_step(stamp, 1.0)] = m.publish_time_ns
    return times


def loop_rate(bag: Path) -> float:
    est = publish_times(bag, "/target/estimate")["/target/estimate"]
    first, last = min(est), max(est)
    return (last - first) / ((est[last] - est[first]) / 1e9)


def command_latency_ms(bag: Path) -> np.ndarray:
    """Per step k: publication of cmd(k+1) minus the latest publication of a measurement of step k."""
    meas = {t: v for t, v in publish_times(bag, "measurement").items()}
    cmds = {t: v for t, v in publish_times(bag, "cmd_heading").items()}
    latencies = []
    steps = set.intersection(*(set(v) for v in meas.values()))
    for k in sorted(steps):
        last_meas = max(v[k] for v in meas.values())
        sent = [v.get(k + 1) for v in cmds.values()]
        if all(s is not None for s in sent):
            latencies.append((max(sent) - last_meas) / 1e6)
    return np.array(latencies)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="write the figures here (atomically)")
    parser.add_argument("--steps", type=int, default=900)
    parser.add_argument("--realtime-steps", type=int, default=300)
    args = parser.parse_args()
    results: dict = {}
    with tempfile.TemporaryDirectory(prefix="uavtrack-bench-") as tmp:
        tmp = Path(tmp)
        lock = run_system(["--steps", str(args.steps)], tmp / "lockstep")
        results["lockstep_n2"] = {
            "steps": args.steps,
            "command_wall_s": lock["command_wall_s"],
            "summary_wall_s": lock["wall_s"],
            "loop_steps_per_s": loop_rate(tmp / "lockstep" / "bag"),
            "real_time_factor_whole_command": args.steps / lock["command_wall_s"],
            "peak_rss_all_processes_mb": lock["peak_rss_mb"],
            "position_rmse": lock["position_rmse"],
        }
        rt = run_system(["--steps", str(args.realtime_steps), "--mode", "realtime", "--rate", "10"], tmp / "realtime")
        lat = command_latency_ms(tmp / "realtime" / "bag")
        results["realtime_dt_0.1s"] = {
            "steps": args.realtime_steps,
            "measurement_to_next_command_ms_p50": float(np.percentile(lat, 50)),
            "measurement_to_next_command_ms_p99": float(np.percentile(lat, 99)),
            "samples": int(lat.size),
            "missing_measurements": rt.get("missing_measurements"),
            "late_measurements": rt.get("late_measurements"),
            "final_position_error": rt["final_position_error"],
        }
        n8 = run_system(["--steps", str(args.steps), "--uavs", "8"], tmp / "n8")
        results["lockstep_n8"] = {
            "steps": args.steps,
            "command_wall_s": n8["command_wall_s"],
            "loop_steps_per_s": loop_rate(tmp / "n8" / "bag"),
            "peak_rss_all_processes_mb": n8["peak_rss_mb"],
        }
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        write_json_atomic(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
