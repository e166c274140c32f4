"""``uavtrack study run|report`` with the real engine: a LocalCluster, an external ``dask scheduler`` with two
``dask worker`` processes (one killed mid-study), ``--resume`` after SIGINT, and bad input refused with exit 2.

Every study flies the same cells (2 team sizes x none, osa, mem x 4 seeds x 30 steps) with different chunks,
worker counts and clusters; their results tables must be equal, and each row equal ``simulate`` of its seed."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uavtrack_core import metrics
from uavtrack_core.simulation import simulate
from uavtrack_tools.cli import build_parser
from uavtrack_tools.study import store
from uavtrack_tools.study.spec import load_spec

BIN = Path(sys.executable).parent
UAVTRACK = [sys.executable, "-m", "uavtrack_tools.cli"]
SPEC = {"controllers": ["none", "osa", "mem"], "seeds": 4, "steps": 30, "grid": {"uavs": [2, 3]}}
TASKS_OF_CHUNK_1 = 2 * 2 * 4      # points x groups ([osa], [none, mem]) x seeds


def write_spec(path: Path, **changes) -> Path:
    path.write_text(json.dumps({**SPEC, **changes}))     # JSON is YAML
    return path


def study(args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*UAVTRACK, "study", *args], capture_output=True, text=True, timeout=timeout)


def parts(directory: Path) -> list:
    return sorted((directory / store.RESULTS).glob("*.parquet"))


def results(directory: Path):
    """The results table without its measurement column (the base's compute time per step)."""
    return store.read_results(directory).drop_columns(["step_ms"])


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} in {timeout} s")
        time.sleep(0.02)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A study on an embedded LocalCluster of 2 workers, chunks of 2 seeds, and its report."""
    root = tmp_path_factory.mktemp("clean")
    out = root / "study"
    done = study(["run", str(write_spec(root / "spec.yaml", chunk=2)), "--out", str(out), "--workers", "2"])
    assert done.returncode == 0, done.stderr
    report = study(["report", str(out)])
    assert report.returncode == 0, report.stderr
    return out, done


def test_local_cluster_summary_and_progress(clean):
    out, done = clean
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["cells"]) == 2 * 3 and summary["tasks"] == 2 * 2 * 2
    for cell in summary["cells"]:
        assert {"params", "controller", "seeds", "rmse_mean", "nees_mean", "pcrlb_mean",
                "diverged_fraction"} <= set(cell)
        assert cell["seeds"] == 4 and set(cell["params"]) == {"uavs"} and np.isfinite(cell["rmse_mean"])
    assert summary["wall_s"] > 0 and summary["controller_steps"] == 24 * 30 and summary["controller_steps_per_s"] > 0
    lines = [line for line in done.stderr.splitlines() if line.startswith("progress: ")]
    assert lines[-1].startswith("progress: 24/24 seeds, 8/8 tasks,") and lines[-1].endswith("2 workers")
    assert "seeds/s, ETA" in lines[-1] and len(lines) <= 11


def test_each_row_equals_simulate_of_its_seed(clean):
    """Bit for bit: the stored figures and per-step arrays are those of ``simulate`` of that seed alone."""
    out, _ = clean
    spec = load_spec(out.parent / "spec.yaml")
    table = store.read_results(out)
    assert table.num_rows == 24 and table.column("uavs").to_pylist() == [2] * 12 + [3] * 12
    arrays = {name: store.curves(table, name) for name in store.CURVES}
    for i, (point, controller, seed) in enumerate(zip(*(table.column(c).to_pylist()
                                                        for c in ("point", "controller", "seed")))):
        scenario = spec.points[point].scenario
        reference = metrics.run_metrics(simulate(scenario, controller, seed=seed, steps=30), scenario)
        for name in store.CURVES:
            np.testing.assert_array_equal(arrays[name][i], getattr(reference, name))
        assert table.column("final_error")[i].as_py() == reference.final_error
        assert table.column("rmse")[i].as_py() == float(np.sqrt(np.mean(reference.squared_error[1:])))
        assert table.column("diverged")[i].as_py() == reference.diverged


def test_report_has_every_section_and_plot(clean):
    out, _ = clean
    text = (out / "report.md").read_text()
    for heading in ("## Cells", "## By `uavs`", "### Point 0: uavs = 2", "### Point 1: uavs = 3"):
        assert heading in text
    assert "| none / osa | 4 |" in text and "| osa / mem | 4 |" in text and "bootstrap 95% CI" in text
    images = [line.split("(")[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert len(images) == 4 and all((out / image).stat().st_size > 10_000 for image in images)


def test_external_cluster_with_a_worker_killed_mid_study(clean, tmp_path):
    """``dask scheduler`` + two ``dask worker`` processes; one is SIGKILLed once the first tasks are in: its
    tasks run again on the other, and the results equal the clean run's (chunks of 1 seed here)."""
    address_file = tmp_path / "scheduler.json"
    started = []
    try:
        started.append(subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                         "--no-dashboard", "--scheduler-file", str(address_file)],
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        wait_until(address_file.exists, 30, "scheduler file")
        wait_until(lambda: json.loads(address_file.read_text() or "{}").get("address"), 30, "scheduler address")
        address = json.loads(address_file.read_text())["address"]
        for _ in range(2):
            started.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                                             "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "study"
        run = subprocess.Popen([*UAVTRACK, "study", "run", str(write_spec(tmp_path / "spec.yaml", chunk=1)), "--out",
                                str(out), "--scheduler", address, "--quiet"], stderr=subprocess.PIPE, text=True)
        started.append(run)
        wait_until(lambda: len(parts(out)) >= 2 or run.poll() is not None, 60, "finished task")
        assert run.poll() is None and len(parts(out)) < TASKS_OF_CHUNK_1
        started[1].kill()
        assert started[1].wait(10) == -signal.SIGKILL
        _, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        assert len(parts(out)) == TASKS_OF_CHUNK_1
        assert results(out).equals(results(clean[0]))
        assert json.loads((out / "summary.json").read_text())["cells"][0]["rmse_mean"] > 0
    finally:
        for process in reversed(started):
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()


def test_resume_after_sigint_flies_only_the_missing_tasks(clean, tmp_path):
    spec, out = write_spec(tmp_path / "spec.yaml", chunk=1), tmp_path / "study"
    run = subprocess.Popen([*UAVTRACK, "study", "run", str(spec), "--out", str(out), "--workers", "1", "--quiet"],
                           stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: len(parts(out)) >= 2 or run.poll() is not None, 60, "finished task")
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=30)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 130 and "--resume" in err
    kept = len(parts(out))
    assert 2 <= kept < TASKS_OF_CHUNK_1 and not (out / "summary.json").exists()
    assert not list((out / store.RESULTS).glob(".*.tmp"))
    again = study(["run", str(spec), "--out", str(out), "--workers", "2", "--quiet"])
    assert again.returncode == 2 and "--resume" in again.stderr         # a study is there: not without --resume
    resumed = study(["run", str(spec), "--out", str(out), "--resume", "--workers", "2", "--quiet"])
    assert resumed.returncode == 0, resumed.stderr
    sessions = json.loads((out / store.STUDY_FILE).read_text())["sessions"]
    assert [s["finished"] for s in sessions] == [False, True] and sessions[1]["tasks"] == TASKS_OF_CHUNK_1 - kept
    assert results(out).equals(results(clean[0]))
    other = write_spec(tmp_path / "other.yaml", chunk=1, seeds=5)
    refused = study(["run", str(other), "--out", str(out), "--resume", "--quiet"])
    assert refused.returncode == 2 and "'seeds' differs" in refused.stderr


@pytest.mark.parametrize("changes, named", [
    ({"grid": {"no_such_parameter": [1, 2]}}, "unknown key 'no_such_parameter'"),
    ({"parameters": {"measurement.delay_variance": -1.0}}, "measurement.delay_variance"),
    ({"grid": {"turn_limit": [0.2, 9.0]}}, "key 'turn_limit' = 9.0"),
    ({"controllers": ["osa", "warp-drive"]}, "unknown controller 'warp-drive'"),
    ({"grid": {"uavs": []}}, "grid key 'uavs' has no values: the grid is empty"),
    ({"grid": {}}, "the grid is empty"),
    ({"seed_count": 3}, "unknown spec key 'seed_count'"),
    ({"grid": {"targets": [1, 3]}, "controllers": ["osa", "mem-global"]}, "'mem-global' cannot fly point 1"),
    ({"controllers": ["osa", "nearest"]}, "'nearest' gives each UAV its nearest track"),
    ({"grid": {"clutter_rate": [-1.0]}}, "key 'clutter_rate' = -1.0"),
])
def test_bad_spec_exit_2_naming_it_nothing_written(tmp_path, capsys, changes, named):
    out = tmp_path / "study"
    parser = build_parser()
    args = parser.parse_args(["study", "run", str(write_spec(tmp_path / "spec.yaml", **changes)), "--out", str(out)])
    assert args.handler(args, parser) == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_a_scheduler_that_does_not_answer(tmp_path):
    """Nothing listens there: exit 2 naming the address within 10 s (the default 5 s connect timeout)."""
    import socket

    with socket.socket() as probe:      # a port that was free a moment ago, closed again: nobody answers there
        probe.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
    out = tmp_path / "study"
    started = time.monotonic()
    done = study(["run", str(write_spec(tmp_path / "spec.yaml")), "--out", str(out), "--scheduler", address], 30)
    assert time.monotonic() - started < 10
    assert done.returncode == 2 and f"scheduler {address} does not answer" in done.stderr
    assert not out.exists()


def test_a_missing_spec_file_is_named(tmp_path, capsys):
    parser = build_parser()
    args = parser.parse_args(["study", "run", str(tmp_path / "nowhere.yaml"), "--out", str(tmp_path / "study")])
    assert args.handler(args, parser) == 2
    assert f"cannot read spec {tmp_path / 'nowhere.yaml'}" in capsys.readouterr().err


def test_keys_parameters_aliases_and_a_special_key_hooked_in_with_a_line(monkeypatch):
    from uavtrack_core.scenario import load_scenario
    from uavtrack_tools.study import keys

    assert keys.canonical_key("delay_variance") == "measurement.delay_variance"
    assert keys.canonical_key("turn_limit") == keys.canonical_key("uav.turn_limit") == "uav.turn_limit"
    scenario = keys.apply_keys(load_scenario(), {"uavs": 4, "turn_limit": 0.2, "measurement.doppler_variance": 3.0})
    assert (scenario.n_uavs, scenario.turn_limit, scenario.doppler_variance) == (4, 0.2, 3.0)
    monkeypatch.setitem(keys.SPECIAL_KEYS, "fast", lambda s, v: s.with_parameters(**{"uav.speed": 2.0 * v}))
    assert keys.apply_keys(load_scenario(), {"fast": 10.0}).uav_speed == 20.0
    assert keys.apply_keys(load_scenario(), {"team.architecture": "decentralized"}).team.decentralized


def test_a_grid_over_the_architecture_flies_the_decentralized_team_beside_the_base(tmp_path):
    """team.architecture and team.links in the grid: a decentralized point's rows are ``simulate_team``'s
    figures of their seed (the worst UAV's RMSE), a centralized one's ``simulate``'s; a controller the team
    cannot fly is refused naming it."""
    from uavtrack_core.decentralized.metrics import team_summary
    from uavtrack_core.decentralized.simulation import simulate_team

    out = tmp_path / "study"
    spec_path = write_spec(tmp_path / "spec.yaml", controllers=["osa", "mem"], seeds=2, steps=20,
                           grid={"team.architecture": ["centralized", "decentralized"], "team.links": ["full", "ring"]})
    done = study(["run", str(spec_path), "--out", str(out), "--workers", "1"])
    assert done.returncode == 0, done.stderr
    spec = load_spec(spec_path)
    rows = store.read_results(out).to_pylist()
    assert len(rows) == 4 * 2 * 2
    for row in rows:
        scenario = spec.points[row["point"]].scenario.with_parameters(controller=row["controller"])
        if scenario.team.decentralized:
            expected = team_summary(simulate_team(scenario, row["seed"], 20), scenario)
            assert row["rmse"] == expected["position_rmse"] and row["diverged"] == expected["diverged"]
            assert row["nees_mean"] == pytest.approx(np.mean(expected["per_uav_nees_mean"]), rel=1e-12)
        else:
            run = simulate(scenario, row["controller"], seed=row["seed"], steps=20)
            assert row["rmse"] == pytest.approx(metrics.run_summary(run, scenario)["position_rmse"], rel=1e-12)
    bad = write_spec(tmp_path / "bad.yaml", controllers=["osa-rh"], grid={"team.architecture": ["decentralized"]})
    refused = study(["run", str(bad), "--out", str(tmp_path / "bad")])
    assert refused.returncode == 2 and "'osa-rh' cannot fly point" in refused.stderr, refused.stderr


def test_a_grid_of_many_targets_flies_simulate_multi(tmp_path):
    """The multi-target keys in the grid: each row's figures are ``simulate_multi``'s of its seed, the summary
    and the report give GOSPA per cell."""
    from uavtrack_core.multitarget.simulation import simulate_multi, summary

    out = tmp_path / "study"
    spec_path = write_spec(tmp_path / "spec.yaml", controllers=["none", "osa"], seeds=2, steps=20,
                           parameters={"uavs": 3, "detection_probability": 0.9},
                           grid={"targets": [2], "clutter_rate": [0.0, 2.0]})
    done = study(["run", str(spec_path), "--out", str(out), "--workers", "1"])
    assert done.returncode == 0, done.stderr
    spec = load_spec(spec_path)
    table = store.read_results(out)
    for row in table.to_pylist():
        scenario = spec.points[row["point"]].scenario
        expected = summary(simulate_multi(scenario, row["controller"], row["seed"], 20), scenario)
        for key in ("gospa_mean", "ospa_mean", "targets_tracked_fraction", "false_tracks", "track_swaps"):
            assert row[key] == expected[key], key
        assert row["rmse"] != row["rmse"]              # NaN: not a single target's figure
    cells = json.loads((out / "summary.json").read_text())["cells"]
    assert len(cells) == 4 and all(c["gospa_mean"] > 0 and c["rmse_mean"] is None for c in cells)
    report = study(["report", str(out)])
    assert report.returncode == 0, report.stderr
    text = (out / "report.md").read_text()
    assert "Cells with many targets" in text and "per-seed GOSPA ratio" in text
    assert (out / "figures" / "gospa-p0001.png").is_file()
