"""Progress: a line per tenth of the total on a pipe, a tqdm bar on a terminal, nothing when disabled."""

from __future__ import annotations

import io
import subprocess
import sys

from uavtrack_core.progress import Progress


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_a_pipe_gets_one_line_per_tenth_ending_at_the_total():
    stream = io.StringIO()
    with Progress(100, "seeds", stream=stream) as progress:
        for done in range(101):
            progress.update(done)
    assert lines(stream) == [f"progress: {done}/100 seeds" for done in range(0, 101, 10)]


def test_a_pipe_line_per_tenth_reached_when_the_count_jumps():
    """Counts arrive a task (6 seeds) at a time: one line for each count that reaches a new tenth,
    never two for one tenth, the last at the total; the first count gets a line whatever it is."""
    stream = io.StringIO()
    progress = Progress(50, "runs", stream=stream)
    for done in (6, 12, 18, 24, 30, 36, 42, 48, 50):
        progress.update(done)
        progress.update(done)       # a repeat adds nothing
    progress.close()
    assert lines(stream) == [f"progress: {done}/50 runs" for done in (6, 12, 18, 24, 30, 36, 42, 48, 50)]
    stream = io.StringIO()
    progress = Progress(7, "runs", stream=stream)
    for done in range(8):
        progress.update(done)
    assert lines(stream)[-1] == "progress: 7/7 runs" and len(lines(stream)) == 8
    stream = io.StringIO()
    progress = Progress(1000, "runs", stream=stream)
    for done in range(1, 1001):
        progress.update(done)
    assert len(lines(stream)) == 11 and lines(stream)[0] == "progress: 1/1000 runs"
    assert [line.split()[1] for line in lines(stream)[1:]] == [f"{done}/1000" for done in range(100, 1001, 100)]


def test_disabled_writes_nothing():
    for stream in (io.StringIO(), Terminal()):
        with Progress(10, "seeds", enabled=False, stream=stream) as progress:
            for done in range(11):
                progress.update(done)
        assert stream.getvalue() == ""


def test_a_terminal_gets_a_tqdm_bar():
    stream = Terminal()
    with Progress(4, "seeds", stream=stream) as progress:
        for done in range(1, 5):
            progress.update(done)
    out = stream.getvalue()
    assert "progress:" not in out
    assert "\r" in out and "4/4" in out and "seeds/s" in out      # tqdm's redrawn line: count, rate


def test_tqdm_is_imported_for_a_terminal_only():
    code = ("import io, sys\n"
            "from uavtrack_core.progress import Progress\n"
            "p = Progress(3, 'seeds', stream=io.StringIO()); [p.update(i) for i in range(4)]; p.close()\n"
            "assert 'tqdm' not in sys.modules, 'tqdm imported for a pipe'\n"
            "class T(io.StringIO):\n"
            "    def isatty(self): return True\n"
            "Progress(3, 'seeds', stream=T()).close()\n"
            "assert 'tqdm' in sys.modules\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
