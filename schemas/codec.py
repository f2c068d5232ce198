"""Column decoding of CDR messages: a vectorised fixed-layout path and a generic fallback.

Both produce the same columns (see `schemas.frames`): nested fields joined with `_`, a
`builtin_interfaces/Time` as one `<name>_ns` Int64, fixed or uniform-length numeric arrays
flattened as `<name>_<i>`. The fixed-layout path computes every field's byte offset from the first
message (string and sequence lengths included), checks that every message shares that layout, and
decodes all of them with one numpy structured dtype: no Python work per message.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
from rosbags.typesys.store import Typestore

from schemas.types import typestore

CDR_LE_HEADER = b"\x00\x01\x00\x00"
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")

# (numpy dtype, polars dtype) per ROS primitive
PRIMITIVES: dict[str, tuple[str, pl.DataType]] = {
    "bool": ("?", pl.Boolean()),
    "byte": ("u1", pl.UInt8()),
    "octet": ("u1", pl.UInt8()),
    "char": ("u1", pl.UInt8()),
    "uint8": ("u1", pl.UInt8()),
    "int8": ("i1", pl.Int8()),
    "uint16": ("<u2", pl.UInt16()),
    "int16": ("<i2", pl.Int16()),
    "uint32": ("<u4", pl.UInt32()),
    "int32": ("<i4", pl.Int32()),
    "uint64": ("<u8", pl.UInt64()),
    "int64": ("<i8", pl.Int64()),
    "float32": ("<f4", pl.Float32()),
    "float64": ("<f8", pl.Float64()),
}

# rosbags Nodetype values
BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4


class NotFixedLayout(Exception):
    """The messages cannot be decoded with one structured dtype; use the generic path."""


@dataclass(frozen=True)
class Leaf:
    """One output field at a fixed byte offset (from the start of the message bytes)."""

    name: str
    kind: str  # "prim", "string" or "time"
    offset: int
    dtype: str = ""
    count: int | None = None  # None: scalar; n: array of n elements
    size: int = 0  # string length without the NUL


def _align(pos: int, size: int) -> int:
    return (pos + size - 1) // size * size


class _LayoutWalker:
    """Computes the byte layout of one concrete message (CDR body offsets + 4-byte header)."""

    def __init__(self, store: Typestore, data: bytes) -> None:
        self.store = store
        self.data = data
        self.leaves: list[Leaf] = []
        self.length_checks: list[tuple[int, int]] = []  # (offset of a uint32 length, value)

    def _u32(self, pos: int) -> int:
        if pos + 8 > len(self.data) + 4:
            raise NotFixedLayout("message shorter than its layout")
        value: int = struct.unpack_from("<I", self.data, pos + 4)[0]
        return value

    def walk(self, typename: str, pos: int, prefix: str) -> int:
        fields: Any = self.store.fielddefs[typename][1]
        for name, (kind, detail) in fields:
            full = f"{prefix}{name}"
            if kind == NAME:
                if detail in TIME_TYPES:
                    pos = _align(pos, 4)
                    self.leaves.append(Leaf(full + "_ns", "time", pos + 4))
                    pos += 8
                else:
                    pos = self.walk(detail, pos, full + "_")
            elif kind == BASE:
                pos = self._base(full, detail[0], pos)
            elif kind in (ARRAY, SEQUENCE):
                (elem_kind, elem), count = detail
                if elem_kind != BASE or elem[0] == "string":
                    raise NotFixedLayout(f"{full}: array of {elem}")
                if kind == SEQUENCE:
                    pos = _align(pos, 4)
                    count = self._u32(pos)
                    self.length_checks.append((pos + 4, count))
                    pos += 4
                np_dtype = PRIMITIVES[elem[0]][0]
                size = np.dtype(np_dtype).itemsize
                if count:
                    pos = _align(pos, size)
                self.leaves.append(Leaf(full, "prim", pos + 4, np_dtype, count))
                pos += size * count
            else:
                raise NotFixedLayout(f"{full}: unsupported node type {kind}")
        return pos

    def _base(self, name: str, prim: str, pos: int) -> int:
        if prim == "string":
            pos = _align(pos, 4)
            length = self._u32(pos)
            self.length_checks.append((pos + 4, length))
            self.leaves.append(Leaf(name, "string", pos + 8, size=max(length - 1, 0)))
            return pos + 4 + length
        np_dtype = PRIMITIVES[prim][0]
        size = np.dtype(np_dtype).itemsize
        pos = _align(pos, size)
        self.leaves.append(Leaf(name, "prim", pos + 4, np_dtype))
        return pos + size


@dataclass(frozen=True)
class FixedLayout:
    """The byte layout shared by every message of one stream."""

    typename: str
    length: int
    leaves: tuple[Leaf, ...]
    length_checks: tuple[tuple[int, int], ...]

    @classmethod
    def of(cls, typename: str, first: bytes, store: Typestore | None = None) -> FixedLayout:
        """The layout of `first` by the definitions in `store` (default: today's); raises
        NotFixedLayout when none applies."""
        if first[:4] != CDR_LE_HEADER:
            raise NotFixedLayout("not little-endian CDR")
        walker = _LayoutWalker(store or typestore(), first)
        end = walker.walk(typename, 0, "")
        if end + 4 > len(first):
            raise NotFixedLayout("message shorter than its layout")
        return cls(typename, len(first), tuple(walker.leaves), tuple(walker.length_checks))

    def decode(self, rows: npt.NDArray[np.uint8]) -> dict[str, pl.Series]:
        """Columns from an (N, length) array of message bytes."""
        if rows.ndim != 2 or rows.shape[1] != self.length:
            raise NotFixedLayout("messages differ in length")
        rows = np.ascontiguousarray(rows)
        for offset, value in self.length_checks:
            lengths = rows[:, offset : offset + 4].copy().view("<u4").ravel()
            if not np.all(lengths == value):
                raise NotFixedLayout("string or sequence lengths differ between messages")
        if not np.all(rows[:, :4] == np.frombuffer(CDR_LE_HEADER, np.uint8)):
            raise NotFixedLayout("not little-endian CDR")
        columns: dict[str, pl.Series] = {}
        for leaf in self.leaves:
            columns.update(self._leaf_columns(leaf, rows))
        return columns

    def _leaf_columns(self, leaf: Leaf, rows: npt.NDArray[np.uint8]) -> dict[str, pl.Series]:
        n = rows.shape[0]
        if leaf.kind == "time":
            raw = rows[:, leaf.offset : leaf.offset + 8].copy()
            sec = raw[:, :4].copy().view("<i4").ravel().astype(np.int64)
            nsec = raw[:, 4:].copy().view("<u4").ravel().astype(np.int64)
            return {leaf.name: pl.Series(leaf.name, sec * 1_000_000_000 + nsec, pl.Int64)}
        if leaf.kind == "string":
            raw = rows[:, leaf.offset : leaf.offset + leaf.size]
            if n == 0:
                return {leaf.name: pl.Series(leaf.name, [], pl.String)}
            if np.all(raw == raw[0]):  # the usual case: one frame_id for the stream
                value = bytes(raw[0]).decode("utf-8", "replace")
                return {leaf.name: pl.Series(leaf.name, [value], pl.String).extend_constant(value, n - 1)}
            text = raw.copy().view(f"S{leaf.size}").ravel()
            decoded = np.char.decode(text, "utf-8", "replace")
            return {leaf.name: pl.Series(leaf.name, decoded, pl.String)}
        dtype = np.dtype(leaf.dtype)
        count = 1 if leaf.count is None else leaf.count
        raw = rows[:, leaf.offset : leaf.offset + dtype.itemsize * count].copy()
        values = raw.view(dtype).reshape(n, count)
        pl_dtype = _polars_dtype(leaf.dtype)
        if leaf.count is None:
            return {leaf.name: pl.Series(leaf.name, values[:, 0], pl_dtype)}
        return {
            f"{leaf.name}_{i}": pl.Series(f"{leaf.name}_{i}", values[:, i], pl_dtype) for i in range(count)
        }


def _polars_dtype(np_dtype: str) -> pl.DataType:
    for candidate, pl_dtype in PRIMITIVES.values():
        if candidate == np_dtype:
            return pl_dtype
    raise KeyError(np_dtype)


# -- generic path -------------------------------------------------------------------------------


class _GenericColumns:
    """Accumulates flattened message values column by column."""

    def __init__(self, typename: str, store: Typestore) -> None:
        self.typename = typename
        self.store = store
        self.values: dict[str, list[Any]] = {}
        self.kinds: dict[str, tuple[str, pl.DataType | None]] = {}

    def add(self, message: object) -> None:
        self._walk(self.typename, message, "")

    def _put(self, name: str, kind: str, dtype: pl.DataType | None, value: Any) -> None:
        if name not in self.values:
            self.values[name] = []
            self.kinds[name] = (kind, dtype)
        self.values[name].append(value)

    def _walk(self, typename: str, message: object, prefix: str) -> None:
        fields: Any = self.store.fielddefs[typename][1]
        for name, (kind, detail) in fields:
            full = f"{prefix}{name}"
            value = getattr(message, name)
            if kind == NAME:
                if detail in TIME_TYPES:
                    self._put(
                        full + "_ns",
                        "scalar",
                        pl.Int64(),
                        value.sec * 1_000_000_000 + value.nanosec,
                    )
                else:
                    self._walk(detail, value, full + "_")
            elif kind == BASE:
                prim = detail[0]
                dtype = pl.String() if prim == "string" else PRIMITIVES[prim][1]
                self._put(full, "scalar", dtype, value)
            else:
                (elem_kind, elem), _ = detail
                if elem_kind == BASE and elem[0] != "string":
                    self._put(full, "array", PRIMITIVES[elem[0]][1], np.asarray(value))
                else:
                    self._put(
                        full,
                        "object",
                        None,
                        [_to_python(self.store, elem_kind, elem, v) for v in value],
                    )

    def columns(self) -> dict[str, pl.Series]:
        out: dict[str, pl.Series] = {}
        for name, values in self.values.items():
            kind, dtype = self.kinds[name]
            if kind == "scalar":
                out[name] = pl.Series(name, values, dtype)
            elif kind == "array":
                assert dtype is not None
                lengths = {len(v) for v in values}
                if len(lengths) == 1:
                    stacked = np.stack(values) if values else np.empty((0, 0))
                    for i in range(stacked.shape[1]):
                        out[f"{name}_{i}"] = pl.Series(f"{name}_{i}", stacked[:, i], dtype)
                else:
                    out[name] = pl.Series(name, [v.tolist() for v in values], pl.List(dtype))
            else:
                out[name] = pl.Series(name, values)
        return out


def _to_python(store: Typestore, kind: int, detail: Any, value: Any) -> Any:
    if kind == BASE:
        return value
    if kind == NAME:
        if detail in TIME_TYPES:
            return value.sec * 1_000_000_000 + value.nanosec
        fields: Any = store.fielddefs[detail][1]
        return {n: _to_python(store, k, d, getattr(value, n)) for n, (k, d) in fields}
    (elem_kind, elem), _ = detail
    return [_to_python(store, elem_kind, elem, v) for v in value]


def decode_generic(
    typename: str, messages: list[object], store: Typestore | None = None
) -> dict[str, pl.Series]:
    """Columns from deserialised messages (the per-message fallback), by the definitions in
    `store` (default: today's)."""
    columns = _GenericColumns(typename, store or typestore())
    for message in messages:
        columns.add(message)
    return columns.columns()
