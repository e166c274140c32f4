"""Settings for every test of the repository (``tests/`` and each package's ``test/``, under ``make test``
and ``colcon test`` alike): the hypothesis profiles."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# Property tests: CI (CI=true) replays the same examples every run with no example database, so a
# fresh clone's result never depends on luck or on what an earlier run found; local runs explore new
# examples each time and keep the failures they find in .hypothesis/. HYPOTHESIS_PROFILE overrides;
# ``thorough`` runs 10000 examples per property (tests that set their own count keep it). No profile
# has a per-example deadline: on a loaded 2-core machine an example's wall time says nothing about the
# code (hypothesis's default 200 ms failed a round-trip test at load 9-15).
settings.register_profile("ci", max_examples=150, derandomize=True, database=None, print_blob=True,
                          deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=150, print_blob=True, deadline=None)
settings.register_profile("thorough", max_examples=10000, print_blob=True, database=None, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))
