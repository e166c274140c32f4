"""A study's progress on stderr: tasks and seed runs done, seed runs per second, ETA and workers alive.

A bar on a terminal (``uavtrack_core.progress.Progress``'s tqdm bar, the tasks and workers as its postfix),
a line per tenth of the seed runs on a pipe (``progress: 120/1000 seeds, 3/40 tasks, 12.5 seeds/s, ETA 70 s,
2 workers``). A seed run is one (cell, seed): a row of the results. Rate and ETA count the runs flown since
this command started.
"""

from __future__ import annotations

import time

from uavtrack_core.progress import Progress


class StudyProgress(Progress):
    """``Progress`` over the seed runs of a study, told the tasks and workers too (``report``)."""

    def __init__(self, total_runs: int, total_tasks: int, done_runs: int = 0, done_tasks: int = 0,
                 enabled: bool = True, stream=None):
        super().__init__(total_runs, "seeds", enabled, stream)
        self.tasks = (done_tasks, total_tasks)
        self.workers = 0
        self._start = (time.perf_counter(), done_runs)
        if self._bar is not None:     # the resumed runs are where the bar starts, not part of its rate
            self._bar.initial = self._bar.n = self._bar.last_print_n = done_runs
            self._bar.refresh()
        self.done = done_runs

    def report(self, done_runs: int, done_tasks: int, workers: int) -> None:
        """The counts so far (seed runs and tasks, flown by this command and by the one resumed) and the
        workers alive."""
        self.tasks = (done_tasks, self.tasks[1])
        self.workers = workers
        note = f"tasks {done_tasks}/{self.tasks[1]}, {workers} workers"
        if self._bar is not None:
            self._bar.set_postfix_str(note, refresh=False)
            self.update(done_runs)
            self._bar.refresh()
            return
        if not self.enabled:
            return
        done_runs = max(self.done, int(done_runs))
        tenth = 10 if self.total <= 0 else min(10, 10 * done_runs // self.total)
        self.done = done_runs
        if tenth > self._tenth:
            self._tenth = tenth
            self.stream.write(f"progress: {self.line()}\n")
            self.stream.flush()

    def line(self) -> str:
        """``120/1000 seeds, 3/40 tasks, 12.5 seeds/s, ETA 70 s, 2 workers``."""
        started, first = self._start
        elapsed = time.perf_counter() - started
        rate = (self.done - first) / elapsed if elapsed > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:.0f} s" if rate > 0 else "?"
        return (f"{self.done}/{self.total} seeds, {self.tasks[0]}/{self.tasks[1]} tasks, {rate:.3g} seeds/s, "
                f"ETA {eta}, {self.workers} workers")
