"""A ROS 1 bag's messages of some topics as arrays, a chunk at a time instead of a message at a time.

rosbags' reader yields one message per Python iteration (~15 µs each, most of an import's reading
time). This reads the same messages from the index rosbags has already parsed: every chunk the
topics need is decompressed once, and each message record (header length, header fields `op`,
`conn` and `time`, data length, data) is located with numpy. When a topic's messages share one
length, its payloads come out as one (n, length) byte array, which the layout engine decodes in
one call; otherwise as a list of byte strings.

Anything this does not expect (a connection record at an indexed offset, a header of another
shape, a message running past its chunk) raises `BulkUnsupported`, and the caller reads the bag
message by message instead, where rosbags reports what is wrong.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

MSGDATA_OP = 2
_U32 = struct.Struct("<I")


class BulkUnsupported(Exception):  # a signal to fall back, not an error for the user
    """The bag holds something the bulk path does not read: read it message by message."""


@dataclass(frozen=True, slots=True)
class TopicMessages:
    """One topic's messages in rosbags' order (receive time, stable)."""

    times_ns: npt.NDArray[np.int64]
    rows: npt.NDArray[np.uint8] | list[bytes]  # (n, length) when every payload has one length

    def __len__(self) -> int:
        return int(self.times_ns.size)

    def blobs(self) -> list[bytes]:
        """The payloads as byte strings (for decoding one by one)."""
        rows = self.rows
        return [r.tobytes() for r in rows] if isinstance(rows, np.ndarray) else list(rows)


def read_topics(
    path: Path, reader: Any, connections: Sequence[Any], topics: Collection[str]
) -> dict[str, TopicMessages]:
    """The messages of `topics` from an open rosbags `rosbag1.Reader` over `path`."""
    wanted = [c for c in connections if c.topic in topics]
    indexes: Mapping[int, list[Any]] = reader.indexes
    # IndexData(time, chunk_pos, offset) is a tuple: numpy converts the lists without a Python loop
    entries = {c.id: np.array(indexes[c.id], dtype=np.int64).reshape(-1, 3) for c in wanted}
    positions = (
        np.unique(np.concatenate([e[:, 1] for e in entries.values()])) if entries else np.zeros(0, np.int64)
    )
    chunk, bases = _chunks(path, reader.chunks, positions.tolist())
    starts_of = np.array([bases[int(p)][0] for p in positions], dtype=np.int64)
    ends_of = starts_of + np.array([bases[int(p)][1] for p in positions], dtype=np.int64)
    out: dict[str, TopicMessages] = {}
    for topic in dict.fromkeys(c.topic for c in wanted):
        parts = [(c.id, entries[c.id]) for c in wanted if c.topic == topic]
        ids = np.concatenate([np.full(len(e), cid, dtype=np.int64) for cid, e in parts])
        table = np.concatenate([e for _, e in parts])
        order = np.argsort(table[:, 0], kind="stable")  # rosbags merges connections by time, stably
        table, ids = table[order], ids[order]
        which = np.searchsorted(positions, table[:, 1])  # each message's chunk
        offsets = starts_of[which] + table[:, 2]
        out[topic] = TopicMessages(table[:, 0].copy(), _payloads(chunk, offsets, ends_of[which], ids))
    return out


def _chunks(
    path: Path, chunks: Mapping[int, Any], positions: Sequence[int]
) -> tuple[npt.NDArray[np.uint8], dict[int, tuple[int, int]]]:
    """The decompressed chunks at `positions`, joined, and where each starts and how long it is."""
    parts: list[bytes] = []
    bases: dict[int, tuple[int, int]] = {}
    size = 0
    with path.open("rb") as f:
        for pos in positions:
            info = chunks[pos]
            f.seek(info.datapos)
            data = info.decompressor(f.read(info.datasize))
            bases[pos] = (size, len(data))
            parts.append(data)
            size += len(data)
    return np.frombuffer(b"".join(parts), dtype=np.uint8), bases


def _u32(chunk: npt.NDArray[np.uint8], at: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Little-endian uint32 at each offset."""
    b = chunk[at[:, None] + np.arange(4)].astype(np.int64)
    out: npt.NDArray[np.int64] = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16) | (b[:, 3] << 24)
    return out


def _payloads(
    chunk: npt.NDArray[np.uint8],
    offsets: npt.NDArray[np.int64],
    limits: npt.NDArray[np.int64],
    conn_ids: npt.NDArray[np.int64],
) -> npt.NDArray[np.uint8] | list[bytes]:
    """The message data at record offsets (each within its chunk's `limits`)."""
    if offsets.size == 0:
        return np.zeros((0, 0), dtype=np.uint8)
    if np.any(offsets + 4 > limits):
        raise BulkUnsupported("an index points outside its chunk")
    header_len = _u32(chunk, offsets)
    length = int(header_len[0])
    if np.any(header_len != length) or np.any(offsets + 8 + length > limits):
        raise BulkUnsupported("message headers differ in length")
    _check_headers(chunk, offsets, length, conn_ids)
    data_len = _u32(chunk, offsets + 4 + length)
    start = offsets + 8 + length
    if np.any(start + data_len > limits):
        raise BulkUnsupported("a message runs past its chunk")
    n = int(data_len[0])
    if np.all(data_len == n) and n > 0:
        windows = np.lib.stride_tricks.sliding_window_view(chunk, n)
        rows: npt.NDArray[np.uint8] = windows[start]
        return rows
    return [chunk[s : s + k].tobytes() for s, k in zip(start.tolist(), data_len.tolist(), strict=True)]


def _check_headers(
    chunk: npt.NDArray[np.uint8], offsets: npt.NDArray[np.int64], length: int, conn_ids: npt.NDArray[np.int64]
) -> None:
    """Every header has the first one's fields at the same places: `op` = message data, and
    `conn` = the connection the index filed it under."""
    first = int(offsets[0]) + 4
    fields = _fields(chunk[first : first + length].tobytes())
    if set(fields) != {"op", "conn", "time"} or fields["op"][1] != 1 or fields["conn"][1] != 4:
        raise BulkUnsupported("not a message data header")
    headers = np.lib.stride_tricks.sliding_window_view(chunk, length)[offsets + 4]
    names = np.ones(length, dtype=np.bool_)
    for at, size in fields.values():
        names[at : at + size] = False  # the values differ; the lengths and names must not
    if np.any(headers[:, names] != headers[0, names]):
        raise BulkUnsupported("message headers differ in shape")
    op_at, _ = fields["op"]
    if np.any(headers[:, op_at] != MSGDATA_OP):
        raise BulkUnsupported("an indexed record is not message data")
    conn_at, _ = fields["conn"]
    conn = headers[:, conn_at : conn_at + 4].copy().view("<u4").ravel().astype(np.int64)
    if np.any(conn != conn_ids):
        raise BulkUnsupported("an indexed message belongs to another connection")


def _fields(header: bytes) -> dict[str, tuple[int, int]]:
    """name -> (offset of its value in the header, value length) of a ROS 1 record header."""
    out: dict[str, tuple[int, int]] = {}
    pos = 0
    while pos + 4 <= len(header):
        (size,) = _U32.unpack_from(header, pos)
        field = header[pos + 4 : pos + 4 + size]
        name, eq, _ = field.partition(b"=")
        if not eq or pos + 4 + size > len(header):
            raise BulkUnsupported("a header field without a name")
        out[name.decode("ascii", "replace")] = (pos + 4 + len(name) + 1, size - len(name) - 1)
        pos += 4 + size
    if pos != len(header):
        raise BulkUnsupported("a header field runs past its header")
    return out
