"""The decentralized team's peer messages: measurement records and intents as PointCloud2 rows of float64.

``/uavN/peer``: one packet per step, a row per record ``(sender, step, tau, doppler, x, y, heading)``
(the UAV's own first, then its relays; ``decentralized.fusion.Record``); ``/uavN/intent``: one row
``(sender, step, round, x, y, heading)`` per best-response round (``decentralized.planning.Intent``).
The header's stamp is the step, the frame the sender's ``uavN/base_link``. Senders and steps are
exact integers in float64; every value crosses bit for bit.
"""

from __future__ import annotations

from uavtrack_core.decentralized.fusion import RECORD_FIELDS, Record
from uavtrack_core.decentralized.planning import INTENT_FIELDS, Intent
from uavtrack_msgs_py import topics
from uavtrack_msgs_py.cdr import CdrError
from uavtrack_msgs_py.clouds import cloud_cdr, cloud_from_cdr
from uavtrack_msgs_py.stamps import nanoseconds_step, step_nanoseconds


def records_cdr(index: int, records, step: int, dt: float) -> bytes:
    """UAV ``index``'s packet of step k, serialized."""
    rows = [[r.sender, r.step, r.tau, r.doppler, r.x, r.y, r.heading] for r in records]
    return cloud_cdr(step_nanoseconds(step, dt), topics.uav_frame(index), RECORD_FIELDS, rows)


def records_from_cdr(data: bytes, dt: float) -> tuple[list[Record], int]:
    """(records, step) of a serialized packet (``CdrError`` for other bytes)."""
    stamp, _frame, rows = cloud_from_cdr(data, RECORD_FIELDS)
    records = [Record(int(s), int(k), float(tau), float(f), float(x), float(y), float(h))
               for s, k, tau, f, x, y, h in rows.tolist()]
    return records, nanoseconds_step(stamp, dt)


def intent_cdr(intent: Intent, dt: float) -> bytes:
    """One intent, serialized."""
    i = intent
    return cloud_cdr(step_nanoseconds(i.step, dt), topics.uav_frame(i.sender), INTENT_FIELDS,
                     [[i.sender, i.step, i.round, i.x, i.y, i.heading]])


def intent_from_cdr(data: bytes) -> Intent:
    """The intent of a serialized ``/uavN/intent`` (``CdrError`` for other bytes)."""
    _stamp, _frame, rows = cloud_from_cdr(data, INTENT_FIELDS)
    if rows.shape[0] != 1:
        raise CdrError(f"an intent is one point, got {rows.shape[0]}")
    (s, k, r, x, y, h), = rows.tolist()
    return Intent(int(s), int(k), int(r), float(x), float(y), float(h))
