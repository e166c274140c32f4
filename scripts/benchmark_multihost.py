#!/usr/bin/env python3
"""The graph across hosts against one host, measured in one run; prints and writes JSON.

Configurations, interleaved in each repetition (each run on a domain id of its own):

* ``one_host``: ``run_system.py`` as it is (every process on this machine, Fast DDS over shared memory).
* ``hosts``: ``run_multihost.py``: every process in its own network namespace, UDP only, multicast discovery.
* ``hosts_lossy``: the same with 5% of uav1's incoming packets dropped (iptables; skipped without it).
* ``hosts_realtime``, ``hosts_realtime_lossy``: realtime (``--rate``) across hosts, without and with the
  5% loss: the missing and late measurement counts and the errors.
* ``secure_one_host``: ``run_system.py --secure`` (TLS over TCP on one host);
  ``secure_hosts``, ``secure_hosts_lossy``: ``run_multihost.py --secure``, without and with the 5% loss;
  ``secure_hosts_cut``: realtime over TLS across hosts with uav1's host cut off for 20 steps at step 60:
  how many steps (and seconds) after the link came back the base used uav1 again.

Lockstep figures: loop steps/s (first to last estimate, from summary.json's timings) and command to
first estimate; the ratios hosts / one_host and hosts_lossy / hosts are taken within each repetition,
then their median. Needs root and iproute2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from uavtrack_tools.net import linkfaults, netns
from uavtrack_tools.ros.domains import claim_domain_id, isolated_environment

ROOT = Path(__file__).resolve().parents[1]


def run(script: str, out: Path, args: list[str]) -> dict:
    with claim_domain_id() as claim:
        env = isolated_environment(claim.domain_id)
        cmd = [sys.executable, str(ROOT / "scripts" / script), "--domain-id", str(claim.domain_id), "--out", str(out),
               "--quiet", "--no-plots", "--no-record", *args]
        result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {result.returncode}:\n{result.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    t = s["timings"]
    loop_s = t["last_estimate_s"] - t["first_estimate_s"]
    figures = {"loop_steps_per_s": s["steps_completed"] / loop_s if loop_s > 0 else None,
               "command_to_first_estimate_s": t["first_estimate_s"], "wall_s": s["wall_s"],
               "position_rmse": s["position_rmse"], "final_position_error": s["final_position_error"]}
    if s["mode"] == "realtime":
        figures.update(missing_measurements=s["missing_measurements"], late_measurements=s["late_measurements"],
                       measurements=s["steps_completed"] * s["uavs"], stale_uavs=s.get("stale_uavs", {}))
    drops = s.get("network", {}).get("drops", {})
    if drops:
        figures["packets"] = drops
    cuts = s.get("network", {}).get("cuts", [])
    rejoined = [f["step"] for f in s.get("faults", []) if f["kind"] == "uav_rejoined"]
    if cuts and len(cuts[0]["events"]) == 2 and rejoined:
        steps = rejoined[0] - cuts[0]["events"][1]["after_step"]
        figures.update(rejoin_after_restore_steps=steps, rejoin_after_restore_s=steps * s["dt"] / s["rate"])
    return figures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--steps", type=int, default=300, help="lockstep steps per run")
    p.add_argument("--realtime-steps", type=int, default=150, help="realtime steps per run (at least 100: "
                   "the secure cut is at step 60 for 20 steps)")
    p.add_argument("--rate", type=float, default=10.0, help="realtime speed-up")
    p.add_argument("--uavs", type=int, default=2)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args(argv)
    reason = netns.unavailable_reason()
    if reason:
        raise SystemExit(f"benchmark_multihost: {reason}")
    lossy = linkfaults.unavailable_reason() is None
    common = ["--uavs", str(args.uavs)]
    lock = [*common, "--steps", str(args.steps)]
    rt = [*common, "--mode", "realtime", "--rate", str(args.rate), "--steps", str(args.realtime_steps)]
    configs = {"one_host": ("run_system.py", lock), "hosts": ("run_multihost.py", lock)}
    if lossy:
        configs["hosts_lossy"] = ("run_multihost.py", [*lock, "--drop", "uav1:0.05"])
    configs["hosts_realtime"] = ("run_multihost.py", rt)
    if lossy:
        configs["hosts_realtime_lossy"] = ("run_multihost.py", [*rt, "--drop", "uav1:0.05"])
    configs["secure_one_host"] = ("run_system.py", [*lock, "--secure"])
    configs["secure_hosts"] = ("run_multihost.py", [*lock, "--secure"])
    if lossy:
        configs["secure_hosts_lossy"] = ("run_multihost.py", [*lock, "--secure", "--drop", "uav1:0.05"])
        configs["secure_hosts_cut"] = ("run_multihost.py", [*rt, "--secure", "--cut", "uav1@60+20"])
    runs = {name: [] for name in configs}
    with tempfile.TemporaryDirectory(prefix="uavtrack-bench-multihost-") as tmp:
        for r in range(args.repeat):
            for name, (script, extra) in configs.items():
                runs[name].append(run(script, Path(tmp) / f"{name}_{r}", extra))
                print(f"benchmark_multihost: repetition {r + 1}/{args.repeat} {name}: "
                      f"{json.dumps(runs[name][-1])}", file=sys.stderr)

    def median(name, key):
        values = [x[key] for x in runs[name] if x.get(key) is not None]
        return statistics.median(values) if values else None

    def ratio(a, b):
        return statistics.median(x["loop_steps_per_s"] / y["loop_steps_per_s"] for x, y in zip(runs[a], runs[b]))

    result = {"uavs": args.uavs, "steps": args.steps, "realtime_steps": args.realtime_steps, "rate": args.rate,
              "repeat": args.repeat, "runs": runs,
              "median_loop_steps_per_s": {name: median(name, "loop_steps_per_s") for name in configs},
              "median_command_to_first_estimate_s": {name: median(name, "command_to_first_estimate_s")
                                                     for name in configs},
              "hosts_over_one_host_rate": ratio("hosts", "one_host"),
              "secure_hosts_over_hosts_rate": ratio("secure_hosts", "hosts"),
              "secure_hosts_over_secure_one_host_rate": ratio("secure_hosts", "secure_one_host")}
    if lossy:
        result["lossy_over_lossless_rate"] = ratio("hosts_lossy", "hosts")
        result["lossy_slowdown"] = 1.0 / result["lossy_over_lossless_rate"]
        result["secure_lossy_over_lossless_rate"] = ratio("secure_hosts_lossy", "secure_hosts")
        result["secure_lossy_slowdown"] = 1.0 / result["secure_lossy_over_lossless_rate"]
        result["secure_hosts_cut_median"] = {key: median("secure_hosts_cut", key) for key in (
            "rejoin_after_restore_steps", "rejoin_after_restore_s", "missing_measurements", "position_rmse")}
    else:
        result["lossy_skipped"] = linkfaults.unavailable_reason()
    for name in ("hosts_realtime", "hosts_realtime_lossy"):
        if name in runs:
            result[f"{name}_median"] = {key: median(name, key) for key in (
                "missing_measurements", "late_measurements", "position_rmse", "final_position_error")}
    from benchmark_stamp import stamped  # scripts/ is on sys.path (the script's own directory)
    result = stamped(result)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
