"""Primitive sequences (a scan's ranges, an image's pixels, a map's cells) read and written as one block of bytes.

cyclonedds' Python IDL reads a ``sequence[float32]`` or ``sequence[uint8]`` element by element into a Python list:
a 640 x 480 RGB frame takes about 25 ms to read and 60 ms to write, a 1,440-beam scan 4 ms to read (this 2-core
machine), which a 30 Hz camera and a 40 Hz LiDAR cannot afford. On the wire such a sequence is a uint32 count and
then the elements back to back (CDR; aligned to the element's size, at most 4 in XCDR2 and 8 in XCDR1):
:class:`BlockSequence` reads and writes exactly that, as one copy, and leaves the DDS type (its XTypes type object,
its hash) as the IDL says. What a message holds after a read:

- ``uint8`` sequences (Image.data): ``bytes``;
- other primitive sequences (LaserScan.ranges, OccupancyGrid.data): :class:`array.array` of the element type
  (``len``, indexing, ``==`` and ``numpy.asarray`` work as on a list; no per-element Python objects).

A write takes a list, a tuple, an ``array.array``, ``bytes`` or a NumPy array. The bytes are those of the element
machine it replaces, checked against the slow machine and against rosbags' serializer in tests/ros2.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np

#: element type -> (array typecode, NumPy dtype, size in bytes)
ELEMENTS: dict[str, tuple[str, str, int]] = {
    "float32": ("f", "f4", 4),
    "float64": ("d", "f8", 8),
    "int8": ("b", "i1", 1),
    "uint8": ("B", "u1", 1),
    "int16": ("h", "i2", 2),
    "uint16": ("H", "u2", 2),
    "int32": ("i", "i4", 4),
    "uint32": ("I", "u4", 4),
}


def _machine_base() -> type:
    from cyclonedds.idl._machinery import Machine

    return Machine  # type: ignore[no-any-return]


class BlockSequence(_machine_base()):  # type: ignore[misc]
    """A cyclonedds IDL machine for an unbounded sequence of one primitive type, read and written as one block."""

    def __init__(self, element: str) -> None:
        self.element = element
        self.code, dtype, self.size = ELEMENTS[element]
        if array(self.code).itemsize != self.size:  # pragma: no cover - a platform whose C types differ
            raise ValueError(f"array typecode {self.code!r} is not {self.size} bytes here")
        self.dtype = np.dtype(dtype)
        self.alignment = 4

    def _swap(self, buffer: Any) -> bool:
        """Whether the buffer's byte order is not this machine's."""
        from cyclonedds.idl._support import Endianness

        return self.size > 1 and buffer.endianness != Endianness.native()

    def serialize(self, buffer: Any, value: Any, serialize_kind: Any = None, key_enabled: Any = None) -> None:
        if isinstance(value, bytes | bytearray | memoryview) and self.size == 1:
            raw = bytes(value)
            n = len(raw)
        else:
            a = np.ascontiguousarray(value, dtype=self.dtype)
            if a.ndim != 1:
                a = a.ravel()
            if self._swap(buffer):
                a = a.byteswap()
            raw, n = a.tobytes(), int(a.size)
        buffer.align(4)
        buffer.write("I", 4, n)
        if n:
            buffer.align(self.size)  # capped at the CDR version's maximum alignment
            buffer.write_bytes(raw)

    def deserialize(self, buffer: Any, deserialize_kind: Any = None, key_enabled: Any = None) -> Any:
        buffer.align(4)
        n = buffer.read("I", 4)
        if n:
            buffer.align(self.size)  # capped at the CDR version's maximum alignment
        raw = buffer.read_bytes(n * self.size) if n else b""
        if self.element == "uint8":
            return raw
        out = array(self.code)
        out.frombytes(raw)
        if self._swap(buffer):
            out.byteswap()
        return out

    def key_scan(self) -> Any:
        from cyclonedds.idl._support import KeyScanner

        return KeyScanner.infinity()

    def cdr_key_machine_op(self, skip: bool) -> Any:  # pragma: no cover - never a key field here
        raise NotImplementedError("a block sequence is not a key")

    def default_initialize(self) -> Any:
        return b"" if self.element == "uint8" else array(self.code)


def install(cls: type, fields: dict[str, str]) -> bool:
    """Read and write ``fields`` (name -> element type) of the IDL struct ``cls`` as blocks, in both of its CDR
    versions; returns False (and leaves ``cls`` as it was) where this cyclonedds lays its machines out otherwise."""
    idl = cls.__idl__  # type: ignore[attr-defined]
    try:
        idl.populate()
        machines = [idl.v1_machine, idl.v2_machine]
        if not all(hasattr(m, "members_machines") and set(fields) <= set(m.members_machines) for m in machines):
            return False
    except Exception:  # pragma: no cover - another cyclonedds
        return False
    for m in machines:
        for name, element in fields.items():
            m.members_machines[name] = BlockSequence(element)
    return True
