"""Fixed byte layouts of ROS messages, derived from a typestore: many messages encoded or decoded
with one numpy structured dtype.

A message type has one fixed layout once its string and sequence lengths are known: every field
then sits at one byte offset. `FixedLayout.of` takes the lengths from a first message (decoding
a stream whose messages share them: our trials, or a foreign bag by the bag's own typestore);
`FixedLayout.plan` takes them from the caller (encoding: the frame_id and array lengths are known
before any message exists). Either way the offsets follow the definitions in the typestore, here
the `.msg` files of `schemas/msg/` (`schemas.types`), so nothing spells a layout out by hand.

Two wire formats: CDR as ROS 2 writes it (a 4-byte encapsulation header, little-endian, each
primitive aligned to its size counted from the end of the header; a string is a uint32 length
counting its NUL, the bytes and the NUL) and ROS 1's (packed, no header, strings without a NUL).

Leaves are named by their dotted field path (`header.frame_id`, `twist.linear.x`, `status.0.name`
for an element of an array of messages); a `builtin_interfaces` Time or Duration is one leaf whose
dtype has the fields `sec` and `nanosec`.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from schemas.types import typestore

BASE, NAME, ARRAY, SEQUENCE = Nodetype.BASE, Nodetype.NAME, Nodetype.ARRAY, Nodetype.SEQUENCE
TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")
CDR_LE = b"\x00\x01"  # encapsulation kind: plain CDR, little-endian (the 2 option bytes follow)
CDR_HEADER = CDR_LE + b"\x00\x00"
SEC, NANOSEC = "sec", "nanosec"

#: numpy dtype of each ROS primitive (little-endian, as both wire formats store them); `byte` is
#: signed, as rosbags (de)serialises it and ROS 1 defines it
PRIMITIVES: dict[str, np.dtype[Any]] = {
    name: np.dtype(code)
    for name, code in {
        "bool": "?", "byte": "i1", "octet": "u1", "char": "u1", "uint8": "u1", "int8": "i1",
        "uint16": "<u2", "int16": "<i2", "uint32": "<u4", "int32": "<i4",
        "uint64": "<u8", "int64": "<i8", "float32": "<f4", "float64": "<f8",
    }.items()
}  # fmt: skip

Rows = npt.NDArray[np.uint8]  # (n, message size): n serialised messages of one layout
Records = npt.NDArray[np.void]  # (n,) the same bytes seen through the layout's structured dtype
LeafKind = Literal["number", "string", "time"]


class NotFixedLayout(Exception):
    """The messages cannot be read with one structured dtype; decode them one by one."""


@dataclass(frozen=True, slots=True)
class Leaf:
    """One value of a message at a fixed byte offset (from the start of the message bytes)."""

    path: str  # dotted field path
    kind: LeafKind
    type: str  # the ROS primitive ("float64", "string") or the time type's name
    offset: int
    dtype: np.dtype[Any]  # of one element; a string's is S<length without NUL>
    count: int | None = None  # None: a scalar; n: an array (or sequence) of n elements

    @property
    def nbytes(self) -> int:
        return self.dtype.itemsize * (1 if self.count is None else self.count)


class _Walk:
    """Lays one message out, field by field: lengths from `data`, else from the plan."""

    def __init__(
        self,
        store: Typestore,
        *,
        ros1: bool,
        data: bytes | None = None,
        strings: Mapping[str, str] | None = None,
        counts: Mapping[str, int] | None = None,
    ) -> None:
        self.store = store
        self.ros1 = ros1
        self.data = data
        self.strings = strings or {}
        self.counts = counts or {}
        self.base = 0 if ros1 else len(CDR_HEADER)  # CDR aligns from the end of its header
        self.pos = self.base
        self.leaves: list[Leaf] = []
        self.lengths: list[tuple[int, int]] = []  # (offset of a uint32 length, its value)
        self.texts: list[tuple[int, bytes]] = []  # planned string contents, for the template
        self.composite: list[str] = []  # arrays of strings or messages (one leaf per element)

    def align(self, size: int) -> None:
        if not self.ros1 and size > 1:
            self.pos += -(self.pos - self.base) % size

    def length(self, planned: int) -> int:
        """A uint32 length at the current position: read from the data, or the planned one."""
        self.align(4)
        value: int
        if self.data is None:
            value = planned
        else:
            if self.pos + 4 > len(self.data):
                raise NotFixedLayout("message shorter than its definition")
            value = struct.unpack_from("<I", self.data, self.pos)[0]
            if value > len(self.data) - self.pos:  # every element takes a byte at least
                raise NotFixedLayout("a length runs past the end of the message")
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
        kind, detail = desc
        if kind == NAME and detail in TIME_TYPES:
            self.time(path, detail)
        elif kind == NAME:
            self.message(detail, f"{path}.")
        elif kind == BASE:
            self.scalar(path, detail[0])
        elif kind in (ARRAY, SEQUENCE):
            element, length = detail
            if kind == ARRAY:
                count = int(length)
            elif self.data is None and path not in self.counts:
                raise ValueError(f"no length planned for the sequence {path}")
            else:
                count = self.length(self.counts.get(path, 0))
            self.array(path, element, count)
        else:
            raise NotFixedLayout(f"{path}: unsupported field kind {kind}")

    def time(self, path: str, typename: str) -> None:
        first = len(self.leaves)
        self.message(typename, f"{path}.")
        parts, self.leaves = self.leaves[first:], self.leaves[:first]
        start = parts[0].offset
        dtype = np.dtype(
            {
                "names": [p.path.rpartition(".")[2] for p in parts],
                "formats": [p.dtype for p in parts],
                "offsets": [p.offset - start for p in parts],
                "itemsize": self.pos - start,
            }
        )
        if dtype.names != (SEC, NANOSEC):
            raise NotFixedLayout(f"{path}: {typename} is not (sec, nanosec)")
        self.leaves.append(Leaf(path, "time", typename, start, dtype))

    def scalar(self, path: str, prim: str) -> None:
        if prim == "string":
            text = self.strings.get(path, "").encode()
            nul = 0 if self.ros1 else 1  # CDR counts the terminating NUL, ROS 1 has none
            length = self.length(len(text) + nul)
            if self.data is None:
                self.texts.append((self.pos, text))
            self.leaves.append(Leaf(path, "string", prim, self.pos, np.dtype(f"S{max(length - nul, 0)}")))
            self.pos += length
            return
        dtype = _primitive(path, prim)
        self.align(dtype.itemsize)
        self.leaves.append(Leaf(path, "number", prim, self.pos, dtype))
        self.pos += dtype.itemsize

    def array(self, path: str, element: Any, count: int) -> None:
        kind, detail = element
        if kind == BASE and detail[0] != "string":
            dtype = _primitive(path, detail[0])
            if count:  # an empty sequence is not padded
                self.align(dtype.itemsize)
            self.leaves.append(Leaf(path, "number", detail[0], self.pos, dtype, count))
            self.pos += dtype.itemsize * count
            return
        self.composite.append(path)
        for i in range(count):
            self.field(f"{path}.{i}", element)


def _primitive(path: str, prim: str) -> np.dtype[Any]:
    dtype = PRIMITIVES.get(prim)
    if dtype is None:
        raise NotFixedLayout(f"{path}: unsupported type {prim}")
    return dtype


def _length_name(i: int) -> str:
    return f"#length{i}"


class FixedLayout:
    """The byte layout shared by every message of one stream, and its structured dtype."""

    def __init__(self, typename: str, walk: _Walk, size: int, template: bytes) -> None:
        self.typename = typename
        self.ros1 = walk.ros1
        self.size = size
        self.leaves = tuple(walk.leaves)
        self.composite = tuple(walk.composite)  # non-empty: some values are in per-element leaves
        self.lengths = tuple(walk.lengths)
        self.template = np.frombuffer(template, dtype=np.uint8)
        fields = [(leaf.path, leaf.dtype if leaf.count is None else (leaf.dtype, (leaf.count,)), leaf.offset)
                  for leaf in self.leaves if leaf.nbytes]  # fmt: skip
        fields += [(_length_name(i), np.dtype("<u4"), offset) for i, (offset, _) in enumerate(self.lengths)]
        if not self.ros1:
            fields.append(("#cdr", np.dtype(("u1", (len(CDR_LE),))), 0))
        self.dtype: np.dtype[np.void] = np.dtype(
            {
                "names": [f[0] for f in fields],
                "formats": [f[1] for f in fields],
                "offsets": [f[2] for f in fields],
                "itemsize": size,
            }
        )
        # what `encode` fills, worked out once: a live tick encodes one row per call
        self._filled = tuple(
            (leaf.path, leaf.kind == "time") for leaf in self.leaves if leaf.kind != "string" and leaf.nbytes
        )
        self._known = frozenset(leaf.path for leaf in self.leaves if leaf.kind != "string")

    @classmethod
    def of(
        cls, typename: str, first: bytes, store: Typestore | None = None, *, ros1: bool = False
    ) -> FixedLayout:
        """The layout of the message `first` by the definitions in `store` (default: today's);
        NotFixedLayout when no fixed layout describes it."""
        first = bytes(first)
        if not ros1 and first[: len(CDR_LE)] != CDR_LE:
            raise NotFixedLayout("not little-endian CDR")
        walk = _Walk(store or typestore(), ros1=ros1, data=first)
        walk.message(typename, "")
        # CDR writers may pad a message to a multiple of 4 bytes
        if walk.pos > len(first) or len(first) - walk.pos > (0 if ros1 else 3):
            raise NotFixedLayout("message size does not match its definition")
        return cls(typename, walk, len(first), first)

    @classmethod
    def plan(
        cls,
        typename: str,
        *,
        strings: Mapping[str, str] | None = None,
        counts: Mapping[str, int] | None = None,
        store: Typestore | None = None,
    ) -> FixedLayout:
        """The CDR layout of `typename` with these string values (default "") and sequence lengths
        (every sequence needs one), for encoding; the template holds everything but the values."""
        walk = _Walk(store or typestore(), ros1=False, strings=strings, counts=counts)
        walk.message(typename, "")
        template = bytearray(walk.pos)
        template[: len(CDR_HEADER)] = CDR_HEADER
        for offset, value in walk.lengths:
            struct.pack_into("<I", template, offset, value)
        for offset, text in walk.texts:
            template[offset : offset + len(text)] = text
        return cls(typename, walk, walk.pos, bytes(template))

    def leaf(self, path: str) -> Leaf | None:
        return next((leaf for leaf in self.leaves if leaf.path == path), None)

    # -- decoding ---------------------------------------------------------------------------
    def records(self, messages: Rows | Sequence[bytes]) -> Records:
        """The messages (an (n, size) byte array or n byte strings) as structured records: a view,
        writable when `messages` is. NotFixedLayout when any has another layout."""
        if isinstance(messages, np.ndarray):
            if messages.ndim != 2 or messages.shape[1] != self.size:
                raise NotFixedLayout("messages differ in length")
            flat = np.ascontiguousarray(messages).reshape(-1)
        else:
            if any(len(m) != self.size for m in messages):
                raise NotFixedLayout("messages differ in length")
            flat = np.frombuffer(b"".join(messages), dtype=np.uint8)
        records: Records = flat.view(self.dtype)
        for i, (_, value) in enumerate(self.lengths):
            if (records[_length_name(i)] != value).any():
                raise NotFixedLayout("string or sequence lengths differ between messages")
        if not self.ros1 and (records["#cdr"] != np.frombuffer(CDR_LE, np.uint8)).any():
            raise NotFixedLayout("not little-endian CDR")
        return records

    # -- encoding ---------------------------------------------------------------------------
    def encode(self, values: Mapping[str, Any], n: int, *, partial: bool = False) -> Rows:
        """n messages: the template with `values` (by leaf path; n values, or one for all) in.

        A time leaf takes nanoseconds. Every number and time leaf needs a value unless `partial`
        (then the template's stays): a field added to the definition is an error here, never a
        silent zero. Strings and lengths are the template's.
        """
        if not self._known.issuperset(values):
            unknown = set(values) - self._known
            raise ValueError(f"{self.typename} has no number or time field {', '.join(sorted(unknown))}")
        rows: Rows = np.empty((n, self.size), dtype=np.uint8)
        rows[:] = self.template
        records = rows.reshape(-1).view(self.dtype)
        for path, is_time in self._filled:
            value = values.get(path)
            if value is None:
                if partial:
                    continue
                raise ValueError(f"{self.typename}: no value for the field {path}")
            if is_time:
                stamp = records[path]
                sec, nanosec = np.divmod(np.asarray(value, dtype=np.int64), 1_000_000_000)
                stamp[SEC] = sec
                stamp[NANOSEC] = nanosec
            else:
                records[path] = value
        return rows
