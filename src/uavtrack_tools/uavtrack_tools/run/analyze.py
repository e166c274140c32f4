"""``uavtrack bag analyze``: a run's figures and plots rebuilt from its bag alone.

run_system stores the effective scenario (the text of its params.yaml), the controller and
the seed in the bag's custom data (``SCENARIO_KEY``, ``CONTROLLER_KEY``, ``SEED_KEY``).
``analyze_bag`` loads that scenario, decodes every message of the run's topics with rclpy,
feeds them to the same ``RunCollector`` the live run used and computes the same
``run_figures``, so its numbers equal the run's summary.json.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from uavtrack_core.files import finite_or_none
from uavtrack_tools.bag.mcap_summary import read_metadata
from uavtrack_tools.bag.metadata import NotABag
from uavtrack_tools.bag.reader import iter_messages, iter_raw_messages, mcap_statistics, read_custom_data
from uavtrack_tools.run.monitor import RunCollector
from uavtrack_tools.run.summary import run_figures

SCENARIO_KEY = "uavtrack.scenario"
CONTROLLER_KEY = "uavtrack.controller"
SEED_KEY = "uavtrack.seed"


class NotARunBag(NotABag):
    """The bag is readable but holds no uavtrack run (no embedded scenario), or a broken one."""


@dataclass
class BagAnalysis:
    """A run rebuilt from a bag: its scenario, the filled collector and the figures."""

    bag_dir: Path
    scenario: object
    collector: object
    figures: dict
    messages_read: dict[str, int] = field(default_factory=dict)
    plots: list[Path] = field(default_factory=list)

    def document(self) -> dict:
        """The analysis as a JSON-able mapping (non-finite floats become null)."""
        sc = self.scenario
        document = {
            "bag": str(self.bag_dir), "controller": self.collector.controller, "seed": self.collector.seed,
            "uavs": sc.n_uavs, "steps": sc.steps, "mode": sc.mode, "rate": sc.rate, "dt": sc.dt,
            **self.figures, "messages_read": dict(self.messages_read),
            "plots": [str(p) for p in self.plots],
        }
        return finite_or_none(document)


def scenario_from_bag(bag_dir):
    """``(scenario, controller, seed)`` of the run recorded in ``bag_dir`` (NotABag / NotARunBag)."""
    from uavtrack_core.scenario import ScenarioError, load_scenario

    bag_dir = Path(bag_dir)
    custom = read_custom_data(bag_dir)
    text = custom.get(SCENARIO_KEY)
    if not text:
        raise NotARunBag(f"bag '{bag_dir}' has no uavtrack scenario (custom data key '{SCENARIO_KEY}' is missing); "
                         f"only bags recorded by scripts/run_system.py can be analysed")
    handle, path = tempfile.mkstemp(prefix="uavtrack_scenario_", suffix=".yaml")
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
        scenario = load_scenario(path)
    except ScenarioError as error:
        raise NotARunBag(f"bag '{bag_dir}': the embedded scenario ('{SCENARIO_KEY}') is invalid: {error}") from error
    finally:
        os.unlink(path)
    controller = custom.get(CONTROLLER_KEY, scenario.controller)
    try:
        seed = int(custom.get(SEED_KEY, scenario.seed))
    except ValueError:
        raise NotARunBag(f"bag '{bag_dir}': custom data '{SEED_KEY}' is not an integer: "
                         f"{custom[SEED_KEY]!r}") from None
    return scenario, controller, seed


def analyze_bag(bag_dir, plots_dir=None) -> BagAnalysis:
    """Rebuild the run of ``bag_dir``; with ``plots_dir``, also write the core's plots there."""
    bag_dir = Path(bag_dir)
    read_metadata(bag_dir)  # NotABag with the reason if this is not a bag directory
    try:
        finished = mcap_statistics(bag_dir) is not None
    except NotABag:
        raise
    except Exception:  # no footer or summary: the file was cut off
        finished = False
    if not finished:
        raise NotABag(f"the MCAP file of '{bag_dir}' is not finished (recording cut off); "
                      f"repair it with: uavtrack bag reindex {bag_dir}")
    scenario, controller, seed = scenario_from_bag(bag_dir)
    if scenario.team.decentralized:
        from uavtrack_tools.run.team import TeamCollector
        collector = TeamCollector(scenario, controller, seed)
    else:
        collector = RunCollector(scenario, controller, seed)
    counts: dict[str, int] = {}
    # a team's collector reads the serialized messages, as the live run reads them
    messages = iter_raw_messages if scenario.team.decentralized else iter_messages
    for message in messages(bag_dir, topics=sorted(collector.handlers)):
        collector.feed(message.topic, message.message)
        counts[message.topic] = counts.get(message.topic, 0) + 1
    analysis = BagAnalysis(bag_dir, scenario, collector, run_figures(scenario, collector), counts)
    if plots_dir is not None and collector.steps_completed >= 1:
        from uavtrack_core.plots import plot_run, plot_team_run

        Path(plots_dir).mkdir(parents=True, exist_ok=True)
        analysis.plots = (plot_team_run(collector.view(), plots_dir) if scenario.team.decentralized
                          else plot_run(collector.run(), plots_dir))
    return analysis


def analysis_text(analysis: BagAnalysis) -> str:
    """The summary table ``uavtrack bag analyze`` prints."""
    f, sc = analysis.figures, analysis.scenario

    def fmt(value, unit="", digits=3):
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            return "-"
        return f"{value:.{digits}f}{unit}" if isinstance(value, float) else f"{value}{unit}"

    rows = [
        ("controller / seed / UAVs", f"{analysis.collector.controller} / {analysis.collector.seed} / {sc.n_uavs}"),
        ("mode", sc.mode + (f" x{sc.rate:g}" if sc.mode == "realtime" else "")),
        ("steps completed", f"{f['steps_completed']} of {sc.steps}"),
        ("position RMSE", fmt(f["position_rmse"], " m")),
        ("final position error", fmt(f["final_position_error"], " m")),
        ("mean NEES (4 dof)", fmt(f["nees_mean"])),
        ("PCRLB (time-avg)", fmt(f["pcrlb_mean"], " m")),
        ("diverged", fmt(f.get("diverged"))),
        ("missing / late measurements", f"{fmt(f.get('missing_measurements'))} / {fmt(f.get('late_measurements'))}"),
        ("measurement->commands p50/p99", f"{fmt(f.get('measurement_to_command_ms_p50'), ' ms', 2)} / "
                                          f"{fmt(f.get('measurement_to_command_ms_p99'), ' ms', 2)}"),
        ("messages read", f"{sum(analysis.messages_read.values())} on {len(analysis.messages_read)} topics"),
    ]
    if f.get("stale_uavs"):
        rows.append(("stale UAVs (first step)", ", ".join(f"{k}: {v}" for k, v in f["stale_uavs"].items())))
    if analysis.plots:
        rows.append(("plots", ", ".join(str(p) for p in analysis.plots)))
    width = max(len(k) for k, _ in rows)
    return "\n".join([f"uavtrack bag: {analysis.bag_dir}"] + [f"  {k:<{width}}  {v}" for k, v in rows])
