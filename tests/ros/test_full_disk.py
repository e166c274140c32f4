"""A full disk loses nothing already written: a run whose bag fills its file system (a small tmpfs, mounted
as root) goes on tracking to its end, says ``recording stopped: no space left on device`` in its log and in
its summary (printed when summary.json cannot be written), exits 1, and its bag gives back every step up to
its last complete chunk (``bag reindex``, on a copy with room to write). The same for a study's results."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from tests.ros.helpers import run_system

NO_SPACE = "recording stopped: no space left on device"


@contextlib.contextmanager
def small_disk(path: Path, size: str):
    """A tmpfs of ``size`` at ``path`` (root only: skipped, with the reason, otherwise)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    path.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_run_whose_bag_fills_the_disk_tracks_on_and_keeps_every_complete_chunk(ros_env, tmp_path):
    from uavtrack_msgs_py import conversions
    from uavtrack_tools.bag import read_bag, reindex_bag

    with small_disk(tmp_path / "disk", "200k") as disk:
        out = disk / "run"
        proc = run_system(ros_env, out, "--steps", "400", timeout=300)
        assert proc.returncode == 1, proc.stderr
        assert f"[run_system]: {NO_SPACE}" in proc.stderr                  # the log line
        assert f"run_system: error: {NO_SPACE}" in proc.stderr
        summary_path = out / "summary.json"
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
        else:                                                             # printed instead
            text = proc.stderr.split("the summary:\n", 1)[1]
            summary = json.JSONDecoder().raw_decode(text)[0]
        assert summary["recording_stopped"] == "no space left on device" and summary["reason"] == NO_SPACE
        assert summary["complete"] and summary["steps_completed"] == 400    # tracking went on to the end
        info = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "bag", "info", str(out / "bag")],
                              capture_output=True, text=True, timeout=120)
        copy = tmp_path / "bag"
        shutil.copytree(out / "bag", copy)
    result = reindex_bag(copy)
    assert result.rebuilt
    steps = sorted(conversions.estimate_from_message(m.message, 1.0)[2]
                   for m in read_bag(copy, topics=["/target/estimate"]))
    assert len(steps) >= 10 and steps == list(range(len(steps))) and len(steps) < 401
    # the counts are those of the messages in the bag, not of those the full disk dropped
    in_bag: dict[str, int] = {}
    for m in read_bag(copy):
        in_bag[m.topic] = in_bag.get(m.topic, 0) + 1
    counted = {topic: n for topic, n in summary["bag_message_counts"].items() if n}
    assert counted == in_bag and counted["/target/estimate"] == len(steps)
    assert info.returncode == 1 and "never closed" in info.stderr, info.stderr
    assert f"Messages:          {sum(in_bag.values())} readable" in info.stderr, info.stderr
    assert all(f"Topic: {topic} | Count: {n}" in info.stderr for topic, n in in_bag.items()), info.stderr


def test_a_study_whose_results_fill_the_disk_stops_and_says_so(tmp_path):
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"controllers": ["none", "osa"], "seeds": 40, "steps": 200, "chunk": 1,
                                "grid": {"uavs": [2, 3]}}))
    with small_disk(tmp_path / "disk", "200k") as disk:
        out = disk / "study"
        done = subprocess.run([sys.executable, "-m", "uavtrack_tools.cli", "study", "run", str(spec), "--out",
                               str(out), "--workers", "1", "--quiet"], capture_output=True, text=True, timeout=600)
        assert done.returncode == 1, done.stderr
        assert "no space left on device" in done.stderr and "--resume" in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr
        written = sorted((out / "results").glob("*.parquet"))
        assert written and not list((out / "results").glob(".*.tmp"))     # whole parts only
        copy = tmp_path / "study"
        shutil.copytree(out, copy)
    from uavtrack_tools.study import store

    assert store.read_results(copy).num_rows >= len(written) == len(store.done_tasks(copy))   # every part reads
