"""Message bytes of one channel straight from an indexed MCAP file, without a loop per message.

An indexed file's summary lists every chunk with the file offset of each channel's MessageIndex
record (pairs of log time and offset into the decompressed chunk). Reading those with numpy and
gathering the message records through a strided view yields all payloads of a channel as one
(N, length) byte array when the channel's messages share one length.
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import zstandard

from schemas.errors import TrialError

MESSAGE_OPCODE = 0x05
CHUNK_OPCODE = 0x06
MESSAGE_INDEX_OPCODE = 0x07
# opcode(1) + record length(8) + channel id(2) + sequence(4) + log time(8) + publish time(8)
MESSAGE_DATA_OFFSET = 1 + 8 + 2 + 4 + 8 + 8
MESSAGE_FIXED_CONTENT = 2 + 4 + 8 + 8


class IndexReadError(TrialError):
    """The indexes do not describe the file; read it linearly instead."""


class ChunkDamagedError(IndexReadError):
    """A chunk's data is damaged: its CRC fails, or it does not decompress or parse."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(f"the chunk at byte {offset} {reason}")
        self.offset = offset
        self.reason = reason


@dataclass(frozen=True)
class DamagedChunk:
    """A chunk whose messages cannot be trusted, with what it held (when the indexes say)."""

    offset: int
    reason: str  # "fails its CRC", "does not decompress (...)", ...
    start_ns: int = 0  # log times of its first and last message (0: unknown)
    end_ns: int = 0
    messages: tuple[tuple[str, int], ...] = ()  # (topic, messages in the chunk), when indexed

    def describe(self, origin_ns: int = 0) -> str:
        """One line: where the chunk is, why it is damaged, what it held."""
        when = ""
        if self.end_ns and origin_ns:
            when = f" ({(self.start_ns - origin_ns) / 1e9:.2f}..{(self.end_ns - origin_ns) / 1e9:.2f} s)"
        held = ", ".join(f"{n} {topic}" for topic, n in self.messages)
        return f"the chunk at byte {self.offset}{when} {self.reason}" + (f"; it holds {held}" if held else "")


@dataclass(frozen=True)
class ChannelBytes:
    """Every message of a channel: log times and payloads of one common length."""

    log_time_ns: npt.NDArray[np.int64]
    rows: npt.NDArray[np.uint8]  # (N, length)


class VariableLength(Exception):
    """The channel's messages differ in length."""


#: Called with a damaged chunk instead of raising; it may raise itself (a strict reader).
OnDamage = Callable[[ChunkDamagedError], None]


_local = threading.local()


def _zstd() -> zstandard.ZstdDecompressor:
    # One per thread: making one costs as much as decompressing a small chunk, and a
    # decompressor may not be used by two threads at once.
    found: zstandard.ZstdDecompressor | None = getattr(_local, "zstd", None)
    if found is None:
        found = _local.zstd = zstandard.ZstdDecompressor()
    return found


def _decompress(compression: str, data: bytes | memoryview, size: int) -> bytes:
    if compression == "zstd":
        return bytes(_zstd().decompress(data, max_output_size=size))
    if compression == "":
        return bytes(data)
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-not-found,import-untyped,unused-ignore]

        return bytes(lz4.frame.decompress(data))
    raise IndexReadError(f"unsupported chunk compression {compression!r}")


def decode_chunk(
    offset: int, compression: str, data: bytes | memoryview, uncompressed_size: int, crc: int
) -> bytes:
    """The records of a chunk, decompressed and checked against its CRC (0: none recorded)."""
    try:
        records = _decompress(compression, data, uncompressed_size)
    except (zstandard.ZstdError, ValueError, RuntimeError, MemoryError) as exc:
        raise ChunkDamagedError(offset, f"does not decompress ({exc})") from exc
    if len(records) != uncompressed_size:
        raise ChunkDamagedError(
            offset, f"decompresses to {len(records)} bytes, not the {uncompressed_size} it records"
        )
    if crc and zlib.crc32(records) != crc:
        raise ChunkDamagedError(offset, "fails its CRC")
    return records


def chunk_payload(buf: memoryview, offset: int, verify_crc: bool = False, *, at: int | None = None) -> bytes:
    """The decompressed records of the chunk record at `offset` of `buf` (`at`: its file offset)."""
    where = offset if at is None else at
    try:
        return _chunk_payload(buf, offset, verify_crc, where)
    except (struct.error, IndexError, ValueError, UnicodeDecodeError) as exc:
        raise IndexReadError(f"unreadable chunk at offset {where}: {exc}") from exc


def _chunk_payload(buf: memoryview, offset: int, verify_crc: bool, where: int) -> bytes:
    if not 0 <= offset < len(buf) or buf[offset] != CHUNK_OPCODE:
        raise IndexReadError(f"no chunk at offset {where}")
    pos = offset + 9 + 16  # opcode, length, start and end time
    uncompressed_size, crc = struct.unpack_from("<QI", buf, pos)
    pos += 12
    (name_len,) = struct.unpack_from("<I", buf, pos)
    compression = bytes(buf[pos + 4 : pos + 4 + name_len]).decode()
    pos += 4 + name_len
    (records_len,) = struct.unpack_from("<Q", buf, pos)
    pos += 8
    if pos + records_len > len(buf):
        raise IndexReadError(f"the chunk at offset {where} runs past the end of the file")
    data = buf[pos : pos + records_len]  # decompressed straight from the file's buffer
    return decode_chunk(where, compression, data, uncompressed_size, crc if verify_crc else 0)


def chunk_records(offset: int, records: bytes) -> list[tuple[int, int, int]]:
    """(opcode, body start, body end) of every record in a chunk's decompressed records."""
    out: list[tuple[int, int, int]] = []
    pos, size = 0, len(records)
    while pos < size:
        if pos + 9 > size:
            raise ChunkDamagedError(offset, f"has a record cut off at byte {pos} of its records")
        opcode, length = struct.unpack_from("<BQ", records, pos)
        end = pos + 9 + length
        if end > size or (opcode == MESSAGE_OPCODE and length < MESSAGE_FIXED_CONTENT):
            raise ChunkDamagedError(offset, f"has a malformed record at byte {pos} of its records")
        out.append((opcode, pos + 9, end))
        pos = end
    return out


def chunk_messages(offset: int, records: bytes, channel_ids: set[int] | None) -> list[tuple[int, int, bytes]]:
    """(log time, channel id, data) of the messages in a chunk's records, in order."""
    out: list[tuple[int, int, bytes]] = []
    for opcode, start, end in chunk_records(offset, records):
        if opcode == MESSAGE_OPCODE:
            channel_id, _, log_time = struct.unpack_from("<HIQ", records, start)
            if channel_ids is None or channel_id in channel_ids:
                out.append((log_time, channel_id, records[start + MESSAGE_FIXED_CONTENT : end]))
    return out


def _message_index_span(buf: memoryview, offset: int) -> tuple[int, int]:
    """(start, byte length) of the (log time, offset) pairs of the MessageIndex at `offset`."""
    if not 0 <= offset < len(buf) - 15 or buf[offset] != MESSAGE_INDEX_OPCODE:
        raise IndexReadError(f"no message index at offset {offset}")
    (records_len,) = struct.unpack_from("<I", buf, offset + 9 + 2)
    if offset + 15 + records_len > len(buf) or records_len % 16:
        raise IndexReadError(f"message index at offset {offset} runs past the end of the file")
    return offset + 15, records_len


def _message_index(buf: memoryview, offset: int) -> npt.NDArray[np.uint64]:
    start, length = _message_index_span(buf, offset)
    pairs = np.frombuffer(buf, dtype="<u8", count=length // 8, offset=start)
    return pairs.reshape(-1, 2)


def channel_bytes(
    buf: memoryview,
    chunk_indexes: Sequence[Any],
    channel_id: int,
    on_damage: OnDamage | None = None,
    *,
    payloads: dict[int, bytes] | None = None,
    joined: dict[tuple[int, ...], npt.NDArray[np.uint8]] | None = None,
) -> ChannelBytes:
    """All messages of `channel_id`, in file order. Raises VariableLength or IndexReadError.

    Every chunk read is checked against its CRC; a damaged one is passed to `on_damage` and left
    out (without `on_damage` the ChunkDamagedError is raised). `payloads` (chunk offset -> checked
    records) is reused and filled, so reading several channels decompresses each chunk once;
    `joined` keeps the last concatenation of chunks, which the next channel reuses when its
    messages lie in the same chunks (a trial's sample and state streams share every chunk). The
    chunks are only decompressed one by one; the messages of all of them are then checked and
    gathered in one pass, since a recording closes a chunk every few samples and per-chunk array
    work would dominate.
    """
    chunks: list[bytes] = []
    chunk_offsets: list[int] = []
    indexes: list[memoryview] = []  # each chunk's (log time, offset) pairs, as bytes
    for index in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset):
        index_offset = index.message_index_offsets.get(channel_id)
        if index_offset is None:
            continue
        start, length = _message_index_span(buf, index_offset)
        if length == 0:
            continue
        found = None if payloads is None else payloads.get(index.chunk_start_offset)
        if found is None:
            try:
                found = chunk_payload(buf, index.chunk_start_offset, verify_crc=True)
            except ChunkDamagedError as exc:
                if on_damage is None:
                    raise
                on_damage(exc)
                continue
            if payloads is not None:
                payloads[index.chunk_start_offset] = found
        chunks.append(found)
        chunk_offsets.append(index.chunk_start_offset)
        indexes.append(buf[start : start + length])
    if not chunks:
        return ChannelBytes(np.empty(0, np.int64), np.empty((0, 0), np.uint8))
    sizes = np.array([len(c) for c in chunks], dtype=np.int64)
    chunk_end = np.cumsum(sizes)
    counts = np.array([len(p) // 16 for p in indexes], dtype=np.int64)
    pairs = np.frombuffer(b"".join(indexes), dtype="<u8").reshape(-1, 2)
    # Offsets into the concatenated records; each message must lie inside its own chunk.
    ends = np.repeat(chunk_end, counts)
    offsets = pairs[:, 1].astype(np.int64) + np.repeat(chunk_end - sizes, counts)
    if np.any(pairs[:, 1] > np.uint64(2**62)) or np.any(offsets + MESSAGE_DATA_OFFSET > ends):
        raise IndexReadError("message index points outside its chunk")
    key = tuple(chunk_offsets)
    records = None if joined is None else joined.get(key)
    if records is None:
        records = np.frombuffer(b"".join(chunks), dtype=np.uint8)
        if joined is not None:
            joined.clear()  # only the last: it is as large as the chunks themselves
            joined[key] = records
    if np.any(records[offsets] != MESSAGE_OPCODE):
        raise IndexReadError("message index points outside its chunk")
    record_lengths = records[offsets[:, None] + np.arange(1, 9)].copy().view("<u8").ravel()
    data_lengths = record_lengths - MESSAGE_FIXED_CONTENT
    if np.any(data_lengths != data_lengths[0]):
        raise VariableLength
    length = int(data_lengths[0])
    if np.any(offsets + MESSAGE_DATA_OFFSET + length > ends):
        raise IndexReadError("message runs past its chunk")
    windows = np.lib.stride_tricks.sliding_window_view(records, max(length, 1))
    rows = windows[offsets + MESSAGE_DATA_OFFSET][:, :length]
    return ChannelBytes(pairs[:, 0].astype(np.int64), rows)


def message_index_count(buf: memoryview, offset: int) -> int:
    """Entries of the MessageIndex record at `offset`."""
    return len(_message_index(buf, offset))


def channel_log_times(
    buf: memoryview, chunk_indexes: Sequence[Any], channel_id: int
) -> npt.NDArray[np.int64]:
    """Log times of every message of a channel, from the message indexes alone."""
    parts = [
        _message_index(buf, index.message_index_offsets[channel_id])[:, 0].astype(np.int64)
        for index in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset)
        if channel_id in index.message_index_offsets
    ]
    return np.concatenate(parts) if parts else np.empty(0, np.int64)
