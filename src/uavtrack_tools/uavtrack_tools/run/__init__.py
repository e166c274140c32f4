"""``run_system``: the whole graph started, supervised, stopped and summarised, in phases (``system``).

- ``options``: the command line and its validation; exit codes.
- ``layout``: the children (sim, UAV or fleet processes, base); ``processes``: starting and stopping them;
  ``startup``: starting them (with --secure in stages, at start gates).
- ``lifecycle``: the lifecycle manager: every managed node configured, activated in order, shut down.
- ``observer``: this process's node, recorder and polling; ``monitor``: the run rebuilt from its messages.
- ``supervision``: node deaths, respawns (the base's from its checkpoint), ``--kill``; ``faultlog``: what
  went wrong, for summary.json; ``failures``: how a run stops early.
- ``secure``, ``live``: the run's secure and live branches.
- ``summary``: the figures, summary.json and the table; ``analyze``: the same figures from a bag.

Uses ``live``, ``secure``, ``bag`` and ``ros``; used by ``net`` and ``cli``.
"""
