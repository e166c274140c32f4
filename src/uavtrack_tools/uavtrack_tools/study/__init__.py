"""Monte-Carlo studies on Dask: a grid of scenario overrides x controllers x seeds, resumable, with a report.

Room (ROS-free: any Dask worker of the project's environment imports it): ``errors`` (``StudyError``: bad input,
exit 2), ``keys`` (grid key -> scenario: parameters, their aliases and the special keys), ``spec`` (the spec
file, checked, its grid expanded into points), ``tasks`` (point x controller group x seed chunk), ``fly`` (the
pure per-task function the workers run), ``store`` (the study directory: ``study.json`` and the Parquet results),
``runner`` (the Dask cluster and the task loop), ``progress``, ``summary`` (``summary.json``), ``engine``
(``run_study``) and ``report`` (Markdown and PNG plots). The engine under it is ``uavtrack_core.montecarlo``;
the command is ``uavtrack study run|report`` (``cli.study``); docs/study.md.
"""
