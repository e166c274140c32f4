"""``uavtrack_msgs_py.rates.WallRate``: what the sim and the base draw and report for people, at most at a
wall-clock rate (a fake monotonic clock: no timing in the test)."""

from __future__ import annotations

from uavtrack_msgs_py import rates


def test_at_most_rate_events_per_wall_second_the_first_and_the_forced_always(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(rates.time, "monotonic", lambda: now[0])
    rate = rates.WallRate(10.0)
    due = []
    for _ in range(100):            # 100 events over one wall second: 10 due, the first among them
        due.append(rate.due())
        now[0] += 0.01
    assert due[0] and sum(due) == 10
    assert rate.due(force=True) and not rate.due()


def test_rate_zero_is_every_event():
    rate = rates.WallRate(0.0)
    assert all(rate.due() for _ in range(1000))
