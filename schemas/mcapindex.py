"""Message bytes of one channel straight from an indexed MCAP file, without a loop per message.

An indexed file's summary lists every chunk with the file offset of each channel's MessageIndex
record (pairs of log time and offset into the decompressed chunk). Reading those with numpy and
gathering the message records through a strided view yields all payloads of a channel as one
(N, length) byte array when the channel's messages share one length.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import zstandard

MESSAGE_OPCODE = 0x05
CHUNK_OPCODE = 0x06
MESSAGE_INDEX_OPCODE = 0x07
# opcode(1) + record length(8) + channel id(2) + sequence(4) + log time(8) + publish time(8)
MESSAGE_DATA_OFFSET = 1 + 8 + 2 + 4 + 8 + 8
MESSAGE_FIXED_CONTENT = 2 + 4 + 8 + 8


class IndexReadError(Exception):
    """The indexes do not describe the file; read it linearly instead."""


@dataclass(frozen=True)
class ChannelBytes:
    """Every message of a channel: log times and payloads of one common length."""

    log_time_ns: npt.NDArray[np.int64]
    rows: npt.NDArray[np.uint8]  # (N, length)


class VariableLength(Exception):
    """The channel's messages differ in length."""


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    if compression == "":
        return data
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-not-found,import-untyped,unused-ignore]

        return bytes(lz4.frame.decompress(data))
    raise IndexReadError(f"unsupported chunk compression {compression!r}")


def chunk_payload(buf: memoryview, offset: int, verify_crc: bool = False) -> bytes:
    """The decompressed records of the chunk record at `offset`."""
    try:
        return _chunk_payload(buf, offset, verify_crc)
    except (struct.error, IndexError, ValueError, zstandard.ZstdError) as exc:
        raise IndexReadError(f"unreadable chunk at offset {offset}: {exc}") from exc


def _chunk_payload(buf: memoryview, offset: int, verify_crc: bool) -> bytes:
    if not 0 <= offset < len(buf) or buf[offset] != CHUNK_OPCODE:
        raise IndexReadError(f"no chunk at offset {offset}")
    pos = offset + 9 + 16  # opcode, length, start and end time
    uncompressed_size, crc = struct.unpack_from("<QI", buf, pos)
    pos += 12
    (name_len,) = struct.unpack_from("<I", buf, pos)
    compression = bytes(buf[pos + 4 : pos + 4 + name_len]).decode()
    pos += 4 + name_len
    (records_len,) = struct.unpack_from("<Q", buf, pos)
    pos += 8
    data = _decompress(compression, bytes(buf[pos : pos + records_len]), uncompressed_size)
    if len(data) != uncompressed_size:
        raise IndexReadError(
            f"chunk at {offset} decompressed to {len(data)} bytes, expected {uncompressed_size}"
        )
    if verify_crc and crc and zlib.crc32(data) != crc:
        raise IndexReadError(f"chunk at offset {offset} fails its CRC")
    return data


def _message_index(buf: memoryview, offset: int) -> npt.NDArray[np.uint64]:
    if not 0 <= offset < len(buf) - 15 or buf[offset] != MESSAGE_INDEX_OPCODE:
        raise IndexReadError(f"no message index at offset {offset}")
    (records_len,) = struct.unpack_from("<I", buf, offset + 9 + 2)
    if offset + 15 + records_len > len(buf) or records_len % 16:
        raise IndexReadError(f"message index at offset {offset} runs past the end of the file")
    pairs = np.frombuffer(buf, dtype="<u8", count=records_len // 8, offset=offset + 15)
    return pairs.reshape(-1, 2)


def channel_bytes(buf: memoryview, chunk_indexes: Sequence[Any], channel_id: int) -> ChannelBytes:
    """All messages of `channel_id`, in file order. Raises VariableLength or IndexReadError."""
    times: list[npt.NDArray[np.int64]] = []
    rows: list[npt.NDArray[np.uint8]] = []
    length: int | None = None
    for index in sorted(chunk_indexes, key=lambda c: c.chunk_start_offset):
        index_offset = index.message_index_offsets.get(channel_id)
        if index_offset is None:
            continue
        pairs = _message_index(buf, index_offset)
        if len(pairs) == 0:
            continue
        chunk = np.frombuffer(chunk_payload(buf, index.chunk_start_offset), dtype=np.uint8)
        offsets = pairs[:, 1].astype(np.int64)
        if offsets.max() + MESSAGE_DATA_OFFSET > len(chunk) or np.any(chunk[offsets] != MESSAGE_OPCODE):
            raise IndexReadError("message index points outside its chunk")
        record_lengths = (
            np.lib.stride_tricks.sliding_window_view(chunk, 8)[offsets + 1].copy().view("<u8").ravel()
        )
        data_lengths = record_lengths - MESSAGE_FIXED_CONTENT
        if np.any(data_lengths != data_lengths[0]) or (length is not None and data_lengths[0] != length):
            raise VariableLength
        length = int(data_lengths[0])
        if offsets.max() + MESSAGE_DATA_OFFSET + length > len(chunk):
            raise IndexReadError("message runs past its chunk")
        windows = np.lib.stride_tricks.sliding_window_view(chunk, max(length, 1))
        rows.append(windows[offsets + MESSAGE_DATA_OFFSET][:, :length])
        times.append(pairs[:, 0].astype(np.int64))
    if not rows:
        return ChannelBytes(np.empty(0, np.int64), np.empty((0, 0), np.uint8))
    return ChannelBytes(np.concatenate(times), np.concatenate(rows))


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


def verify_chunk_crcs(buf: memoryview, chunk_indexes: Sequence[Any]) -> tuple[int, list[int]]:
    """(chunks checked, offsets of chunks whose CRC or decompression failed)."""
    bad: list[int] = []
    for index in chunk_indexes:
        try:
            chunk_payload(buf, index.chunk_start_offset, verify_crc=True)
        except IndexReadError:
            bad.append(index.chunk_start_offset)
    return len(chunk_indexes), bad
