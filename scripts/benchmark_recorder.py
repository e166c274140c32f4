#!/usr/bin/env python3
"""Recorder throughput, and what each storage preset costs: ``uavtrack bag record`` in its own process.

Each trial runs a recorder process and a source in a claimed ROS_DOMAIN_ID:
  * ``blast``: nav_msgs/Odometry, reliable keep_all, published as fast as Python can; reliable keep_all
    never drops, so the figure is the sustained recorded rate (first to last log time).
  * ``paced``: reliable keep_last(1000) at increasing target rates; a trial is lossless if the
    bag holds every message; the highest lossless target rate is reported.
  * ``run_<preset>``: ``uavtrack bag record -a --storage-preset-profile <preset>`` of a lockstep
    ``run_system.py --steps S --no-record`` run (``--wait-for-node``: the recorder has every topic
    before step 0), once per preset (``none``: uavtrack's default storage); lost counts the messages
    missing from /clock, /target/truth and /target/estimate (S + 1 each).
Counts are verified against the bag (metadata.yaml, the MCAP statistics and the messages read back).
Every trial reports the bag's size and the recorder's CPU time (user + system, from when it printed
'Recording to' until it exited) per message recorded.

  scripts/benchmark_recorder.py --json runs/benchmark_recorder.json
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

from uavtrack_tools.ros.procfs import process_stat


def publish(count: int, rate: float, keep_all: bool) -> int:
    """Publisher process: wait for a subscriber, send ``count`` Odometry at ``rate`` (0: flat out)."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    stop = []
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("benchmark_publisher")
    try:
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
                         depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        publisher = node.create_publisher(Odometry, "/odom", qos)
        while publisher.get_subscription_count() == 0 and not stop:
            time.sleep(0.02)
        time.sleep(0.3)
        message = Odometry()
        message.header.frame_id = "map"
        start = time.monotonic()
        for i in range(count):
            if rate:
                delay = start + i / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            message.header.stamp.sec = i
            message.pose.pose.position.x = float(i)
            publisher.publish(message)
        elapsed = time.monotonic() - start
        publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=30))
        print(f"published {count} {elapsed:.6f}", flush=True)
        while not stop:
            time.sleep(0.05)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _wait_line(process: subprocess.Popen, prefix: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            raise RuntimeError(f"{process.args} exited before printing {prefix!r}")
        if line.startswith(prefix):
            return line
    raise TimeoutError(f"{process.args} did not print {prefix!r} within {timeout} s")


def _wait_until_idle(bag: Path, quiet: float = 1.2, timeout: float = 120.0) -> None:
    """Wait until the bag's MCAP stops growing: the recorder flushes every 0.5 s while it has work."""
    deadline, last_size, last_change = time.monotonic() + timeout, -1, time.monotonic()
    while time.monotonic() < deadline:
        size = sum(p.stat().st_size for p in bag.glob("*.mcap"))
        if size != last_size:
            last_size, last_change = size, time.monotonic()
        elif time.monotonic() - last_change >= quiet:
            return
        time.sleep(0.1)


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time a running process has used so far (/proc/PID/stat, fields 14 and 15)."""
    return process_stat(pid).cpu_s


def _stop_recorder(process: subprocess.Popen) -> float:
    """SIGINT the recorder, reap it; its user + system CPU time over its whole life (rusage)."""
    process.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 60
    while True:
        pid, status, usage = os.wait4(process.pid, os.WNOHANG)
        if pid:
            process.returncode = os.waitstatus_to_exitcode(status)
            if process.returncode != 0:
                raise RuntimeError(f"the recorder exited with {process.returncode}")
            return usage.ru_utime + usage.ru_stime
        if time.monotonic() > deadline:
            process.kill()
            raise TimeoutError("the recorder did not finish its bag within 60 s of SIGINT")
        time.sleep(0.05)


def _start_recorder(env: dict, bag: Path, args: list[str]) -> tuple[subprocess.Popen, float]:
    """A ``uavtrack bag record`` process, once it records; and its CPU time spent starting."""
    recorder = subprocess.Popen([sys.executable, "-m", "uavtrack_tools.cli", "bag", "record", *args, "-o", str(bag)],
                                env=env, stdout=subprocess.PIPE, text=True)
    _wait_line(recorder, "Recording to", 30)
    return recorder, _cpu_seconds(recorder.pid)


def bag_figures(bag: Path, recorded_cpu_s: float) -> dict:
    """Counts (checked against each other), span, payload, size and CPU per message of a finished bag."""
    from uavtrack_tools.bag import iter_raw_messages, mcap_statistics, read_metadata

    metadata = read_metadata(bag)
    statistics = mcap_statistics(bag)
    times, payload = [], 0
    for message in iter_raw_messages(bag):
        times.append(message.log_time_ns)
        payload += len(message.message)
    recorded = metadata["message_count"]
    assert recorded == statistics.message_count == len(times), "bag counts disagree"
    span = (max(times) - min(times)) / 1e9 if len(times) > 1 else float("nan")
    bag_bytes = sum(p.stat().st_size for p in bag.glob("*.mcap"))
    return {
        "recorded": recorded, "record_span_seconds": round(span, 4),
        "recorded_rate_hz": round(recorded / span, 1) if span == span and span > 0 else None,
        "payload_mb_per_s": round(payload / span / 1e6, 3) if span == span and span > 0 else None,
        "message_bytes": payload // max(recorded, 1), "bag_bytes": bag_bytes,
        "bag_over_payload": round(bag_bytes / payload, 4) if payload else None,
        "bag_files": len(metadata["relative_file_paths"]),
        "recorder_cpu_s": round(recorded_cpu_s, 3),
        "recorder_cpu_us_per_message": round(recorded_cpu_s / recorded * 1e6, 1) if recorded else None,
    }


def trial(env: dict, workdir: Path, name: str, count: int, rate: float, keep_all: bool) -> dict:
    """Record one publisher run and check the bag against what was published."""
    bag = workdir / name
    recorder, started_cpu = _start_recorder(env, bag, ["/odom"])
    publisher = None
    try:
        publisher = subprocess.Popen([sys.executable, __file__, "--publisher", str(count), str(rate),
                                      "1" if keep_all else "0"], env=env, stdout=subprocess.PIPE, text=True)
        _wait_line(recorder, "Subscribed to topic '/odom'", 20)
        published_line = _wait_line(publisher, "published", 120)
        publish_seconds = float(published_line.split()[2])
        _wait_until_idle(bag)
        cpu = _stop_recorder(recorder) - started_cpu
    finally:
        _stop(recorder)
        if publisher is not None:
            _stop(publisher)
    figures = bag_figures(bag, cpu)
    return {"trial": name, "storage": "none", "qos": "reliable keep_all" if keep_all else "reliable keep_last(1000)",
            "target_rate_hz": rate or None, "published": count, "lost": count - figures["recorded"],
            "publish_seconds": round(publish_seconds, 4), **figures}


def run_trial(env: dict, workdir: Path, preset: str, steps: int) -> dict:
    """Record a lockstep run of ``steps`` steps with every topic into a bag of ``preset``."""
    from uavtrack_tools.bag import read_metadata
    from uavtrack_tools.ros.session import session_node_name

    bag = workdir / f"run_{preset}"
    recorder, started_cpu = _start_recorder(env, bag, ["-a", "--storage-preset-profile", preset])
    try:
        run = subprocess.run([sys.executable, str(Path(__file__).with_name("run_system.py")), "--domain-id",
                              env["ROS_DOMAIN_ID"], "--steps", str(steps), "--no-record", "--no-plots", "--quiet",
                              "--wait-for-node", session_node_name("bag_recorder", recorder.pid),
                              "--out", str(workdir / f"run_dir_{preset}")],
                             env=env, capture_output=True, text=True, timeout=600)
        if run.returncode != 0:
            raise RuntimeError(f"run_system failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
        _wait_until_idle(bag)
        cpu = _stop_recorder(recorder) - started_cpu
    finally:
        _stop(recorder)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in read_metadata(bag)["topics_with_message_count"]}
    lost = sum(steps + 1 - counts.get(topic, 0) for topic in ("/clock", "/target/truth", "/target/estimate"))
    return {"trial": f"run_{preset}", "storage": preset, "qos": "the run's topics (-a)", "target_rate_hz": None,
            "published": None, "lost": lost, "steps": steps, **bag_figures(bag, cpu)}


def main() -> int:
    if len(sys.argv) == 5 and sys.argv[1] == "--publisher":
        return publish(int(sys.argv[2]), float(sys.argv[3]), sys.argv[4] == "1")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--count", type=int, default=20000, help="messages in the flat-out trial")
    parser.add_argument("--rates", default="1000,2000,4000,8000", help="paced trial rates (Hz)")
    parser.add_argument("--seconds", type=float, default=2.0, help="length of each paced trial")
    parser.add_argument("--steps", type=int, default=900, help="steps of the lockstep run recorded per preset")
    parser.add_argument("--presets", default="none,fastwrite,zstd_fast,zstd_small",
                        help="storage presets to record the run with (empty: none)")
    args = parser.parse_args()

    from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment

    results = []
    with claim_domain_id() as claim, tempfile.TemporaryDirectory(prefix="benchmark_recorder_") as tmp:
        env = isolated_environment(claim.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        blast = trial(env, Path(tmp), "blast", args.count, 0.0, keep_all=True)
        results.append(blast)
        print(f"flat out, reliable keep_all: {blast['recorded']}/{blast['published']} recorded, "
              f"{blast['recorded_rate_hz']} msg/s, {blast['payload_mb_per_s']} MB/s "
              f"(publisher took {blast['publish_seconds']} s)", flush=True)
        for rate in [float(r) for r in args.rates.split(",") if r]:
            paced = trial(env, Path(tmp), f"paced_{int(rate)}", int(rate * args.seconds), rate, keep_all=False)
            results.append(paced)
            print(f"paced {rate:.0f} Hz, reliable keep_last(1000): {paced['recorded']}/{paced['published']} "
                  f"recorded ({paced['lost']} lost), {paced['recorded_rate_hz']} msg/s, "
                  f"{paced['payload_mb_per_s']} MB/s", flush=True)
        for preset in [p for p in args.presets.split(",") if p]:
            run = run_trial(env, Path(tmp), preset, args.steps)
            results.append(run)
            print(f"{args.steps}-step run, storage {preset}: {run['recorded']} messages ({run['lost']} lost), "
                  f"bag {run['bag_bytes']} bytes ({run['bag_over_payload']} x the payload), recorder "
                  f"{run['recorder_cpu_us_per_message']} us CPU per message", flush=True)
    lossless = [r["target_rate_hz"] for r in results[1:] if r["lost"] == 0 and r["target_rate_hz"]]
    report = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "lossless_recorded_rate_hz": blast["recorded_rate_hz"] if blast["lost"] == 0 else None,
        "lossless_payload_mb_per_s": blast["payload_mb_per_s"] if blast["lost"] == 0 else None,
        "highest_lossless_paced_rate_hz": max(lossless) if lossless else None,
        "run_steps": args.steps,
        "trials": results,
    }
    print(f"lossless throughput: {report['lossless_recorded_rate_hz']} Odometry/s "
          f"({report['lossless_payload_mb_per_s']} MB/s); highest lossless paced rate: "
          f"{report['highest_lossless_paced_rate_hz']} Hz")
    if args.json:
        from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(stamped(report), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
