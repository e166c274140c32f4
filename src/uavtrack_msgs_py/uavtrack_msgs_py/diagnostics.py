"""The base station's per-step /diagnostics (diagnostic_msgs/DiagnosticArray).

One array per step, stamped with the step. Status ``base_station: filter`` holds
the filter's numbers as key/values; ``state_covariance`` is the full 4x4 P,
row-major in state order (x, y, vx, vy), each float written with ``repr`` so it
reads back exactly. Status ``base_station: uavN link`` per UAV: level STALE when
the base has heard nothing from that UAV for ``STALE_STEPS`` steps or more.
Fault counters of the filter status: ``gated_total`` (NIS gate), ``rejected_<reason>_total``
(dropped at the boundary), ``timeouts_total``, ``covariance_repairs_total``, ``diverging``.
UAV nodes publish status ``uavN: flight`` (hardware id ``uavN``) when their own counters
(clamped / ignored / late commands, failsafe, injected faults) change.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import deserialize_message

from .cdr import CdrReader, CdrWriter
from .stamps import nanoseconds_step, stamp_nanoseconds, stamp_step, step_nanoseconds

FILTER_STATUS = "base_station: filter"
HARDWARE_ID = "base_station"
STALE_STEPS = 2
OK, WARN, ERROR, STALE = (int.from_bytes(level, "little") for level in (
    DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR, DiagnosticStatus.STALE))


def link_status_name(index: int) -> str:
    return f"base_station: uav{index + 1} link"


def uav_status_name(index: int) -> str:
    """Status a UAV node publishes on /diagnostics when one of its fault counters changes."""
    return f"uav{index + 1}: flight"


def team_status_name(index: int) -> str:
    """Status a decentralized team's UAV publishes on /diagnostics each step (its estimate and counters)."""
    return f"uav{index + 1}: team"


def _text(value) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, np.floating):
        return repr(float(value))
    return str(value)


class Status(NamedTuple):
    """One diagnostic_msgs/DiagnosticStatus: ``values`` as (key, text) pairs."""
    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple


def status(name: str, level: int, message: str, values: Mapping[str, object],
           hardware_id: str = HARDWARE_ID) -> Status:
    return Status(level, name, message, hardware_id, tuple((k, _text(v)) for k, v in values.items()))


def covariance_text(covariance: np.ndarray) -> str:
    return ",".join(repr(float(v)) for v in np.asarray(covariance).ravel())


def covariance_from_text(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split(",")]).reshape(4, 4)


def diagnostics_cdr(step: int, dt: float, statuses: list[Status]) -> bytes:
    """Serialized DiagnosticArray of step k."""
    w = CdrWriter()
    w.header(step_nanoseconds(step, dt), "")
    w.uint32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        w.octet(level)
        w.string(name)
        w.string(message)
        w.string(hardware_id)
        w.uint32(len(values))
        for key, text in values:
            w.string(key)
            w.string(text)
    return bytes(w)


def diagnostics_message(step: int, dt: float, statuses: list[Status]) -> DiagnosticArray:
    return deserialize_message(diagnostics_cdr(step, dt, statuses), DiagnosticArray)


class Report(NamedTuple):
    """One DiagnosticArray, read for lookups by status name, as ``status_values`` and ``status_level``
    read a message (the first status of a name; of a repeated key, its last value)."""
    stamp_ns: int
    levels: dict[str, int]
    values: dict[str, dict[str, str]]

    def step(self, dt: float) -> int:
        return nanoseconds_step(self.stamp_ns, dt)


def report_from_cdr(data: bytes) -> Report:
    """The Report of a serialized DiagnosticArray, read field by field (less than half the time of rclpy's
    deserialisation, which builds an object per key/value: 0.41 against 0.91 ms for an N = 32 array);
    raises ``cdr.CdrError`` if the bytes are not one."""
    r = CdrReader(data)
    stamp, _frame = r.header()
    levels: dict[str, int] = {}
    values: dict[str, dict[str, str]] = {}
    for _ in range(r.uint32()):
        level = r.octet()
        name = r.string()
        r.string()                                          # message
        r.string()                                          # hardware_id
        pairs = {}
        for _ in range(r.uint32()):
            key = r.string()
            pairs[key] = r.string()
        if name not in levels:
            levels[name], values[name] = level, pairs
    return Report(stamp, levels, values)


def report_from_message(msg: DiagnosticArray) -> Report:
    levels: dict[str, int] = {}
    values: dict[str, dict[str, str]] = {}
    for st in msg.status:
        if st.name not in levels:
            levels[st.name] = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            values[st.name] = {kv.key: kv.value for kv in st.values}
    return Report(stamp_nanoseconds(msg.header.stamp), levels, values)


def status_values(msg: DiagnosticArray, name: str) -> dict[str, str] | None:
    """Key/values of status ``name`` in ``msg`` (None if absent)."""
    for st in msg.status:
        if st.name == name:
            return {kv.key: kv.value for kv in st.values}
    return None


def status_level(msg: DiagnosticArray, name: str) -> int | None:
    for st in msg.status:
        if st.name == name:
            return st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
    return None


def step_of(msg: DiagnosticArray, dt: float) -> int:
    return stamp_step(msg.header.stamp, dt)
