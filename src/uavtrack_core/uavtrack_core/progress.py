"""Progress of a long job on stderr: a live bar on a terminal, a line per tenth on a pipe.

``Progress(total, unit)`` is told the count done so far with ``update(done)`` and finished with
``close()`` (or used as a context manager). On a terminal (``stream.isatty()``) it draws a tqdm bar
(done/total, rate, ETA); otherwise it writes ``progress: K/N unit`` lines: one at the first count
it is given (the job is going, whatever that count is), then one each time the count reaches a
further tenth of ``total``, the last at ``N/N``: a log or a test reading the pipe sees a few lines,
not a redrawn bar. tqdm is imported only for a terminal. A presentation helper, free of ROS.
"""

from __future__ import annotations

import os
import sys


class Progress:
    """A job's progress over ``total`` units (``unit`` names them); nothing at all if not ``enabled``."""

    def __init__(self, total: int, unit: str = "it", enabled: bool = True, stream=None):
        """``stream`` defaults to ``sys.stderr`` as it is when the Progress is made."""
        self.total = int(total)
        self.unit = unit
        self.enabled = bool(enabled)
        self.stream = sys.stderr if stream is None else stream
        self.done = 0
        self._tenth = -1          # the last tenth of total a line was written for (pipe)
        self._bar = None
        if self.enabled and _is_terminal(self.stream):
            from tqdm import tqdm  # only for a terminal: the piped lines need none of it

            # follow the terminal's size; one that reports none (a pseudo-terminal of size 0, where tqdm
            # would draw nothing) is taken as 80 x 24
            sized = _columns(self.stream) > 0
            self._bar = tqdm(total=self.total, unit=f" {unit}", file=self.stream, dynamic_ncols=sized,
                             ncols=None if sized else 80, nrows=None if sized else 24)

    def update(self, done: int) -> None:
        """``done`` units are done in all (a count, not an increment; a smaller one than before is ignored)."""
        if not self.enabled:
            return
        done = int(done)
        if self._bar is not None:
            if done > self.done:
                self._bar.update(done - self.done)
                self.done = done
            return
        self.done = max(self.done, done)
        tenth = 10 if self.total <= 0 else min(10, 10 * self.done // self.total)
        if tenth > self._tenth:
            self._tenth = tenth
            self.stream.write(f"progress: {self.done}/{self.total} {self.unit}\n")
            self.stream.flush()

    def close(self) -> None:
        """End the bar (its last state stays on the terminal); a pipe needs nothing more."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _is_terminal(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if isatty is not None else False
    except (ValueError, OSError):   # a closed or detached stream
        return False


def _columns(stream) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):   # no file descriptor, or not a terminal's
        return 0
