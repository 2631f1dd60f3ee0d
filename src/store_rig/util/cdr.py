"""Little-endian CDR (XCDR1) writing of ROS 2 messages, without rclpy.

The layout of the RMW's own serializer: a 4-byte encapsulation header (0x00 0x01 0 0), then
each field aligned to its size (counted from the end of that header) with zero padding; a
string is a uint32 length including the terminating NUL, then its bytes; a sequence is a
uint32 count, then its elements.  Equal values therefore give equal bytes.  The inverse is
:class:`store_rig.bag.decode.CdrReader`.
"""
from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

_ZEROS = bytes(8)


class CdrWriter:
    """Append fields in declaration order; :meth:`data` gives the message bytes."""

    def __init__(self):
        self.parts = [b"\x00\x01\x00\x00"]
        self.n = 0                       # bytes after the encapsulation header

    def _pad(self, align: int) -> None:
        p = (-self.n) % align
        if p:
            self.parts.append(_ZEROS[:p])
            self.n += p

    def prim(self, fmt: str, size: int, value: int | float | bool) -> None:
        """One primitive: ``struct`` format character and its size in bytes."""
        self._pad(size)
        self.parts.append(struct.pack("<" + fmt, value))
        self.n += size

    def string(self, text: str) -> None:
        b = text.encode("utf-8") + b"\x00"
        self.prim("I", 4, len(b))
        self.parts.append(b)
        self.n += len(b)

    def f64_sequence(self, values: npt.ArrayLike) -> None:
        a = np.ascontiguousarray(values, dtype="<f8")
        self.prim("I", 4, a.size)
        if a.size:
            self._pad(8)
            self.parts.append(a.tobytes())
            self.n += 8 * a.size

    def header(self, stamp_ns: int, frame_id: str = "") -> None:
        """std_msgs/Header: stamp (int32 s, uint32 ns) and frame_id."""
        self.prim("i", 4, int(stamp_ns // 10 ** 9))
        self.prim("I", 4, int(stamp_ns % 10 ** 9))
        self.string(frame_id)

    def data(self) -> bytes:
        return b"".join(self.parts)
