#!/usr/bin/env python3
"""The offline simulation from the command line (no ROS): one seed, the run's figures as JSON.

    simulate.py [--config FILE] [--controller NAME] [--seed S] [--steps T] [--uavs N]
                [--targets M] [--detection-probability P] [--clutter-rate L]
                [--architecture centralized|decentralized] [--links full|ring|range] [--json OUT]

The scenario and its overrides are run_system's (``scenario.with_overrides``). The paper's single target
runs ``simulation.simulate`` and prints ``metrics.run_summary``; many targets, missed echoes or clutter run
``multitarget.simulation.simulate_multi`` and print its ``summary`` (GOSPA, OSPA, tracked fraction, swaps,
false tracks, the ratio to the known-association bank); a decentralized team (``--architecture``,
``team.*``) runs ``decentralized.simulation.simulate_team`` and prints ``decentralized.metrics.team_summary``.
A bad value exits 2 naming it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from uavtrack_core.decentralized.metrics import team_summary
from uavtrack_core.decentralized.simulation import simulate_team
from uavtrack_core.files import write_json_atomic
from uavtrack_core.metrics import run_summary
from uavtrack_core.multitarget.simulation import simulate_multi, summary
from uavtrack_core.scenario import ScenarioError, load_scenario, with_overrides
from uavtrack_core.simulation import simulate


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=None, help="scenario params file (default: the paper's)")
    p.add_argument("--controller", default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--steps", type=int, default=None)
    p.add_argument("--uavs", type=int, default=None, help="team size (the default formation)")
    p.add_argument("--targets", type=int, default=None, help="number of targets (the file's, then the default spread)")
    p.add_argument("--detection-probability", type=float, default=None)
    p.add_argument("--clutter-rate", type=float, default=None, help="mean false echoes per UAV per step")
    p.add_argument("--architecture", default=None, help="team.architecture: centralized or decentralized")
    p.add_argument("--links", default=None, help="team.links of a decentralized team: full, ring or range")
    p.add_argument("--json", type=Path, default=None, help="also write the figures here (atomically)")
    args = p.parse_args(argv)
    try:
        given = {k: v for k, v in (("seed", args.seed), ("steps", args.steps), ("team.architecture", args.architecture),
                                   ("team.links", args.links)) if v is not None}
        scenario = with_overrides(load_scenario(args.config, **given), args.uavs, args.targets,
                                  args.detection_probability, args.clutter_rate, args.controller)
    except ScenarioError as exc:
        print(f"simulate.py: error: {exc}", file=sys.stderr)
        return 2
    if scenario.team.decentralized:
        figures = team_summary(simulate_team(scenario), scenario)
    elif scenario.multi_target:
        figures = summary(simulate_multi(scenario), scenario)
    else:
        figures = run_summary(simulate(scenario), scenario)
    print(json.dumps(figures, indent=2, default=float))
    if args.json:
        write_json_atomic(args.json, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
