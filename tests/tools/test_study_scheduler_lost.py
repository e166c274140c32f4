"""A study whose Dask scheduler is SIGKILLed says so in one line (the scheduler, the tasks done and written,
the ``--resume`` command) and exits 1; ``--resume`` says how many tasks it skipped and its cells equal an
uninterrupted study's."""

from __future__ import annotations

import json
import signal
import subprocess

from test_study import BIN, TASKS_OF_CHUNK_1, UAVTRACK, clean, parts, results, study, wait_until, write_spec

__all__ = ["clean"]          # the module's fixture: the uninterrupted study


def stop(processes) -> None:
    for process in reversed(processes):
        if process.poll() is None:
            process.kill()
            process.wait()


def test_a_lost_scheduler_gives_one_line_and_resume_finishes_the_study(clean, tmp_path):
    address_file, spec, out = tmp_path / "scheduler.json", write_spec(tmp_path / "spec.yaml", chunk=1), tmp_path / "s"
    started = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                 "--no-dashboard", "--scheduler-file", str(address_file)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        wait_until(lambda: address_file.exists() and json.loads(address_file.read_text() or "{}").get("address"),
                   30, "scheduler address")
        address = json.loads(address_file.read_text())["address"]
        started.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                                         "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        run = subprocess.Popen([*UAVTRACK, "study", "run", str(spec), "--out", str(out), "--scheduler", address,
                                "--quiet"], stderr=subprocess.PIPE, text=True)
        started.append(run)
        wait_until(lambda: len(parts(out)) >= 2 or run.poll() is not None, 60, "finished task")
        assert run.poll() is None and len(parts(out)) < TASKS_OF_CHUNK_1
        started[0].kill()
        assert started[0].wait(10) == -signal.SIGKILL
        _, err = run.communicate(timeout=120)
    finally:
        stop(started)
    assert run.returncode == 1, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    written = len(parts(out))
    assert f"lost the Dask scheduler {address}" in lines[0]
    assert f"{written} of {TASKS_OF_CHUNK_1} tasks done and written" in lines[0]
    assert f"uavtrack study run {spec} --out {out} --resume" in lines[0]
    resumed = study(["run", str(spec), "--out", str(out), "--resume", "--workers", "2", "--quiet"])
    assert resumed.returncode == 0, resumed.stderr
    assert (f"{written} of {TASKS_OF_CHUNK_1} tasks done already, skipped; {TASKS_OF_CHUNK_1 - written} to fly"
            in resumed.stderr)
    assert results(out).equals(results(clean[0]))
