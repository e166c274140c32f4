"""The graph's hot-path messages written straight to their serialized form (CDR), for ``publish(bytes)``.

Building an rclpy message object costs a Python property setter per field, and serializing it
converts every field back again: 70 us for an Odometry, 6 ms for the 34 markers of a 32-UAV base
(py-spy and a micro-benchmark). ``CdrWriter`` appends the fields in the order of the message
definition instead, as Fast DDS's rmw does: XCDR1 little endian (the 4-byte encapsulation header
``00 01 00 00``), each primitive aligned to its size counted from the end of that header, a string
as uint32 length (with its NUL) + bytes + NUL, a sequence as uint32 count + elements, a fixed array
as its elements alone. The tests hold every writer of the graph byte-equal to rclpy's
``serialize_message`` of the same message built field by field.
"""

from __future__ import annotations

import struct

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
_HEADER = len(ENCAPSULATION_CDR_LE)
_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_STAMP = struct.Struct("<iI")
_ZEROS = bytes(8)
_STRUCTS: dict[tuple[str, int], struct.Struct] = {}


def _packer(code: str, count: int) -> struct.Struct:
    key = (code, count)
    packer = _STRUCTS.get(key)
    if packer is None:
        packer = _STRUCTS[key] = struct.Struct(f"<{count}{code}")
    return packer


class CdrWriter:
    """Appends CDR fields to one serialized message; ``bytes()`` is the message."""

    __slots__ = ("buffer",)

    def __init__(self):
        self.buffer = bytearray(ENCAPSULATION_CDR_LE)

    def align(self, size: int) -> None:
        pad = -(len(self.buffer) - _HEADER) % size
        if pad:
            self.buffer += _ZEROS[:pad]

    def uint32(self, value: int) -> None:
        self.align(4)
        self.buffer += _U32.pack(value)

    def int32(self, value: int) -> None:
        self.align(4)
        self.buffer += _I32.pack(value)

    def octet(self, value: int) -> None:
        """uint8, byte, char or bool (0/1)."""
        self.buffer.append(value)

    def float64s(self, *values: float) -> None:
        self.align(8)
        self.buffer += _packer("d", len(values)).pack(*values)

    def float32s(self, *values: float) -> None:
        self.align(4)
        self.buffer += _packer("f", len(values)).pack(*values)

    def string(self, text: str) -> None:
        data = text.encode()
        self.uint32(len(data) + 1)
        self.buffer += data
        self.buffer.append(0)

    def time(self, sec: int, nanosec: int) -> None:
        """builtin_interfaces/Time or Duration."""
        self.align(4)
        self.buffer += _STAMP.pack(sec, nanosec)

    def header(self, nanoseconds: int, frame_id: str) -> None:
        """std_msgs/Header stamped ``nanoseconds`` (non-negative)."""
        self.time(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)
        self.string(frame_id)

    def __bytes__(self) -> bytes:
        return bytes(self.buffer)
