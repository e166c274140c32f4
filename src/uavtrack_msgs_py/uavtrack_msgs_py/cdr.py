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
_U32_BE = struct.Struct(">I")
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

    def stamp(self, nanoseconds: int) -> None:
        """builtin_interfaces/Time of ``nanoseconds`` (non-negative)."""
        self.time(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)

    def header(self, nanoseconds: int, frame_id: str) -> None:
        """std_msgs/Header stamped ``nanoseconds``."""
        self.stamp(nanoseconds)
        self.string(frame_id)

    def __bytes__(self) -> bytes:
        return bytes(self.buffer)


class CdrError(ValueError):
    """Bytes that are not a serialized message of the expected type."""


class CdrReader:
    """Reads the fields of one serialized message in definition order (either byte order; see
    ``CdrWriter``). Too few bytes, an unknown encapsulation or a string without its NUL raise
    ``CdrError``."""

    __slots__ = ("data", "offset", "order", "_u32")

    def __init__(self, data: bytes):
        if len(data) < _HEADER or data[0] != 0 or data[1] not in (0, 1):
            raise CdrError(f"not a CDR message (encapsulation {bytes(data[:2]).hex() or 'missing'})")
        self.data, self.offset, self.order = data, _HEADER, "<" if data[1] == 1 else ">"
        self._u32 = _U32 if data[1] == 1 else _U32_BE

    def _unpack(self, code: str, count: int, size: int) -> tuple:
        self.offset += -(self.offset - _HEADER) % size
        try:
            values = struct.unpack_from(f"{self.order}{count}{code}", self.data, self.offset)
        except struct.error:
            raise CdrError(f"message ends at byte {len(self.data)}, {count * size} more expected at "
                           f"{self.offset}") from None
        self.offset += count * size
        return values

    def uint32(self) -> int:
        offset = self.offset + -(self.offset - _HEADER) % 4       # the hot one (string lengths, counts)
        try:
            (value,) = self._u32.unpack_from(self.data, offset)
        except struct.error:
            raise CdrError(f"message ends at byte {len(self.data)}, 4 more expected at {offset}") from None
        self.offset = offset + 4
        return value

    def octet(self) -> int:
        if self.offset >= len(self.data):
            raise CdrError(f"message ends at byte {len(self.data)}, 1 more expected")
        self.offset += 1
        return self.data[self.offset - 1]

    def float64s(self, count: int) -> tuple:
        return self._unpack("d", count, 8)

    def time(self) -> tuple[int, int]:
        """(sec, nanosec) of a builtin_interfaces/Time."""
        sec = self._unpack("i", 1, 4)[0]
        return sec, self.uint32()

    def string(self) -> str:
        size = self.uint32()
        end = self.offset + size
        if size == 0 or end > len(self.data) or self.data[end - 1] != 0:
            raise CdrError(f"bad string of {size} bytes at byte {self.offset}")
        try:
            text = str(self.data[self.offset:end - 1], "utf-8")     # bytes or a memoryview
        except UnicodeDecodeError as exc:
            raise CdrError(f"string at byte {self.offset} is not UTF-8") from exc
        self.offset = end
        return text

    def header(self) -> tuple[int, str]:
        """(stamp in nanoseconds, frame_id) of a std_msgs/Header."""
        sec, nanosec = self.time()
        return sec * 1_000_000_000 + nanosec, self.string()
