"""``uavtrack study run|report`` (code: ``study``): Monte-Carlo studies on Dask, and their report."""

from __future__ import annotations

import sys
from pathlib import Path

from uavtrack_tools.cli.common import add_verbs

GROUP = "study"
HELP = "Monte-Carlo studies on Dask: run, report"


def register(group, common) -> None:
    verbs = add_verbs(group)
    run = verbs.add_parser(
        "run", parents=[common], help="fly a study's grid x controllers x seeds",
        description="Fly every cell (grid point x controller) of SPEC over its seeds on a Dask cluster (an embedded "
                    "LocalCluster, or --scheduler's), writing each finished task's rows to DIR/results/*.parquet "
                    "and, at the end, DIR/summary.json. Exit 2 on bad input (nothing written), 1 if a task fails, "
                    "130 if interrupted (--resume goes on). Spec format: docs/study.md.")
    run.add_argument("spec", type=Path, metavar="SPEC.yaml")
    run.add_argument("--out", type=Path, required=True, metavar="DIR", help="the study directory")
    run.add_argument("--scheduler", metavar="ADDRESS", default=None,
                     help="a running Dask scheduler (tcp://host:8786); default: a LocalCluster of --workers")
    run.add_argument("--workers", type=int, default=None, metavar="W",
                     help="the LocalCluster's worker processes (default: one per core)")
    run.add_argument("--resume", action="store_true", help="finish the study in DIR: fly only the missing tasks")
    run.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                     help="seconds to wait for --scheduler to answer (default 5)")
    run.add_argument("--quiet", action="store_true", help="no progress on stderr")
    run.set_defaults(handler=_run)

    report = verbs.add_parser(
        "report", parents=[common], help="write a study's Markdown report and plots",
        description="Write DIR/report.md and its PNG plots in DIR/figures/ from a finished study's results: RMSE "
                    "against time with 95%% bands and the PCRLB, NEES against its chi-square bounds, paired "
                    "comparisons of the controllers on the same seeds, and one table per grid axis.")
    report.add_argument("directory", type=Path, metavar="DIR")
    report.set_defaults(handler=_report)


def _run(args, parser) -> int:
    from uavtrack_tools.study import store
    from uavtrack_tools.study.engine import run_study
    from uavtrack_tools.study.errors import StudyError
    from uavtrack_tools.study.runner import SchedulerLost, StudyFailed
    from uavtrack_tools.study.spec import load_spec

    if args.workers is not None and args.workers < 1:
        parser.error("--workers must be at least 1")
    if args.scheduler is not None and args.workers is not None:
        parser.error("--workers is the LocalCluster's: a --scheduler's cluster has the workers started on it")
    try:
        spec = load_spec(args.spec)
        summary = run_study(spec, args.out, args.scheduler, args.workers, args.resume, not args.quiet,
                            args.connect_timeout)
    except StudyError as exc:
        print(f"uavtrack study run: {exc}", file=sys.stderr)
        return 2
    except SchedulerLost as exc:
        print(f"uavtrack study run: {exc}; {exc.tasks_done} of {exc.tasks_total} tasks done and written to "
              f"{args.out / store.RESULTS}; finish with: uavtrack study run {args.spec} --out {args.out} --resume "
              f"(with --scheduler ADDRESS of a running one, or none for a local cluster)", file=sys.stderr)
        return 1
    except StudyFailed as exc:
        print(f"uavtrack study run: {exc}; the finished tasks are in {args.out} (--resume)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"uavtrack study run: interrupted; the finished tasks are in {args.out}: run again with --resume",
              file=sys.stderr)
        return 130
    print(f"{summary['tasks']} tasks, {summary['controller_steps']} controller-steps in {summary['wall_s']:.1f} s "
          f"({summary['controller_steps_per_s']:.0f} controller-steps/s); wrote {args.out / 'summary.json'}")
    return 0


def _report(args, parser) -> int:
    from uavtrack_tools.study.errors import StudyError
    from uavtrack_tools.study.report import write_report

    try:
        path = write_report(args.directory)
    except StudyError as exc:
        print(f"uavtrack study report: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0
