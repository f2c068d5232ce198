"""Vectorised decoding of one topic's messages when they all share one byte layout.

Legacy streams are long runs of identical layouts (six pressures, a header with the same
frame_id, a twist), so instead of deserialising every message, the field offsets are computed
once from the first message, for ROS 1 (packed) or CDR (aligned, 4-byte encapsulation header),
checked against every message (same size, same string and sequence lengths), and all messages are
decoded with one numpy structured dtype. Anything else raises `NotFixedLayout` and the caller
decodes message by message.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

# rosbags Nodetype values
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
_PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("u1", 1), "byte": ("u1", 1), "char": ("u1", 1), "octet": ("u1", 1),
    "int8": ("i1", 1), "uint8": ("u1", 1), "int16": ("<i2", 2), "uint16": ("<u2", 2),
    "int32": ("<i4", 4), "uint32": ("<u4", 4), "int64": ("<i8", 8), "uint64": ("<u8", 8),
    "float32": ("<f4", 4), "float64": ("<f8", 8),
}  # fmt: skip
CDR_LE = b"\x00\x01"


class NotFixedLayout(Exception):
    """The messages do not share one layout; decode them one by one."""


@dataclass(frozen=True, slots=True)
class _Leaf:
    path: str
    offset: int
    dtype: str
    count: int | None  # None: a scalar


class _Walker:
    """Computes the offsets of one concrete message's leaves."""

    def __init__(self, store: Typestore, data: bytes, ros1: bool) -> None:
        self.store = store
        self.data = data
        self.ros1 = ros1
        self.base = 0 if ros1 else 4  # CDR aligns relative to the end of the encapsulation header
        self.pos = self.base
        self.leaves: list[_Leaf] = []
        self.lengths: list[tuple[int, int]] = []  # (offset of a uint32 length, its value)

    def align(self, size: int) -> None:
        if not self.ros1 and size > 1:
            self.pos += -(self.pos - self.base) % size

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.data):
            raise NotFixedLayout("message shorter than its definition")
        value: int = struct.unpack_from("<I", self.data, self.pos)[0]
        self.lengths.append((self.pos, value))
        self.pos += 4
        return value

    def message(self, typename: str, prefix: str) -> None:
        entry = self.store.fielddefs.get(typename)
        if entry is None:
            raise NotFixedLayout(f"no definition of {typename}")
        for name, desc in entry[1]:
            self.field(f"{prefix}{name}", desc)

    def field(self, path: str, desc: Any) -> None:
        kind = desc[0]
        if kind == _NAME:
            self.message(desc[1], f"{path}.")
        elif kind == _BASE:
            self.scalar(path, desc[1][0])
        elif kind in (_ARRAY, _SEQUENCE):
            element, length = desc[1]
            count = int(length) if kind == _ARRAY else self.u32()
            self.array(path, element, count)
        else:
            raise NotFixedLayout(f"unsupported field kind {kind}")

    def scalar(self, path: str, typename: str) -> None:
        if typename == "string":
            n = self.u32()
            self.pos += n
            return
        dtype, size = _PRIMITIVES[typename]
        self.align(size)
        self.leaves.append(_Leaf(path, self.pos, dtype, None))
        self.pos += size

    def array(self, path: str, element: Any, count: int) -> None:
        if element[0] == _BASE and element[1][0] in _PRIMITIVES:
            dtype, size = _PRIMITIVES[element[1][0]]
            if count:
                self.align(size)
                self.leaves.append(_Leaf(path, self.pos, dtype, count))
            self.pos += size * count
            return
        for i in range(count):  # strings or messages: walk each (their lengths are checked)
            self.field(f"{path}.{i}", element)


class FixedLayout:
    """One structured dtype for every message of a topic (built from the first message)."""

    def __init__(self, walker: _Walker, size: int) -> None:
        self.size = size
        leaves = list(walker.leaves)
        # every string and sequence length becomes a checked column too
        self._checks = [(f"__length{i}", value) for i, (_, value) in enumerate(walker.lengths)]
        leaves += [
            _Leaf(name, offset, "<u4", None)
            for (name, _), (offset, _) in zip(self._checks, walker.lengths, strict=True)
        ]
        formats: list[Any] = [
            leaf.dtype if leaf.count is None else (leaf.dtype, (leaf.count,)) for leaf in leaves
        ]
        self.dtype = np.dtype(
            {
                "names": [leaf.path for leaf in leaves],
                "formats": formats,
                "offsets": [leaf.offset for leaf in leaves],
                "itemsize": size,
            }
        )

    @classmethod
    def of(cls, store: Typestore, typename: str, first: bytes, *, ros1: bool) -> FixedLayout:
        if not ros1 and bytes(first[:2]) != CDR_LE:
            raise NotFixedLayout("not little-endian CDR")
        walker = _Walker(store, first, ros1)
        walker.message(typename, "")
        if walker.pos > len(first) or len(first) - walker.pos > (0 if ros1 else 3):
            raise NotFixedLayout("message size does not match its definition")
        return cls(walker, len(first))

    def decode(self, blobs: Sequence[bytes]) -> npt.NDArray[np.void]:
        """All messages as one structured array; NotFixedLayout if any differs in layout."""
        size = self.size
        if any(len(b) != size for b in blobs):
            raise NotFixedLayout("messages differ in size")
        records = np.frombuffer(b"".join(blobs), dtype=self.dtype)
        for name, value in self._checks:
            if (records[name] != value).any():
                raise NotFixedLayout("string or sequence lengths differ")
        return records

    def has(self, path: str) -> bool:
        return self.dtype.names is not None and path in self.dtype.names
