"""A chunked, indexed MCAP writer with a batch path: many messages of one channel in one call.

`mcap.writer.Writer` builds every message record with several Python calls (~8 µs each); a
replayed import writes tens of thousands a second, so this writer packs a batch of equal-sized
payloads (one channel, one call; a live tick's one or two rows alike) with one `struct` call per
record head. Everything else
(header, schemas, channels, metadata, chunks, indexes, statistics, summary, footer) is serialised
by `mcap.records`, so the files are the ones the mcap library writes: schemas and channels in the
data section before their first message, zstd/lz4 chunks with CRCs, one MessageIndex per channel
and chunk, and a summary with schemas, channels, statistics, chunk and metadata indexes and
summary offsets. `tests/schemas/test_mcapwrite.py` reads its files with the mcap reader.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from typing import Any, BinaryIO, Literal

import numpy as np
import numpy.typing as npt
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
Compression = Literal["zstd", "lz4", "none"]

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # the record content before the payload
_MESSAGE = int(Opcode.MESSAGE)  # a plain int packs faster than the enum
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, entries byte length


class _OpenChunk:
    """The records of the chunk being built and, per channel, its (log time, offset) entries."""

    def __init__(self) -> None:
        self.buffer = bytearray()
        # per channel, in insertion order: (first offset, record size, log times) of each batch;
        # the index entries are expanded when the chunk is written (not on every call)
        self.index: dict[int, list[tuple[int, int, list[int]]]] = {}
        self.start_time = 0
        self.end_time = 0
        self.messages = 0

    def note_times(self, first: int, last: int, count: int) -> None:
        self.start_time = first if self.messages == 0 else min(self.start_time, first)
        self.end_time = last if self.messages == 0 else max(self.end_time, last)
        self.messages += count

    def index_bytes(self, channel_id: int) -> bytes:
        """The channel's MessageIndex entries: (log time, offset) per message, in write order."""
        times: list[int] = []
        offsets: list[int] = []
        for base, size, batch in self.index[channel_id]:
            times += batch
            offsets += range(base, base + size * len(batch), size)
        entries = np.empty((len(times), 2), dtype="<u8")
        entries[:, 0] = times
        entries[:, 1] = offsets
        return entries.tobytes()


class McapWriter:
    """Writes one MCAP file to a binary stream (call `start`, then add, then `finish`)."""

    def __init__(self, stream: BinaryIO, *, chunk_size: int = 1024 * 1024, compression: Compression = "zstd"):
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression must be zstd, lz4 or none, got {compression!r}")
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor() if compression == "zstd" else None
        self._builder: Any = RecordBuilder()  # mcap's builder is untyped
        self._chunk = _OpenChunk()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0

    # -- records outside chunks ------------------------------------------------------------
    def start(self, *, profile: str, library: str) -> None:
        self._stream.write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write_record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata={},
        )
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._write_record(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._finalize_chunk()  # metadata sits between chunks, never inside one
        offset = self._stream.tell()
        length = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    # -- messages --------------------------------------------------------------------------
    def add_messages(
        self,
        channel_id: int,
        *,
        first_sequence: int,
        log_times: npt.NDArray[np.int64] | Sequence[int],
        payloads: npt.NDArray[np.uint8] | Sequence[bytes],
    ) -> None:
        """Messages of one channel (log time = publish time): `payloads` is an (N, size) uint8
        array or N bytes; a live tick writes one or two, a replay tick ~100."""
        listed = log_times.tolist() if isinstance(log_times, np.ndarray) else [int(t) for t in log_times]
        n = len(listed)
        if n == 0:
            return
        runs = _payload_runs(payloads, n)
        start = 0
        for count, size, data in runs:  # one run unless the payloads' lengths differ
            self._add_run(channel_id, first_sequence + start, listed[start : start + count], size, data)
            start += count

    def _add_run(
        self, channel_id: int, first_sequence: int, listed: list[int], size: int, data: bytes
    ) -> None:
        """Messages with payloads of one `size`, concatenated in `data`."""
        n = len(listed)
        record = _MESSAGE_HEAD.size + size
        chunk = self._chunk
        buffer, pack, length = chunk.buffer, _MESSAGE_HEAD.pack, _MESSAGE_FIXED + size
        chunk.index.setdefault(channel_id, []).append((len(buffer), record, listed))
        # each record's head packed by `struct`, then its payload: a live tick's rows cost a few µs
        # (an array assembly would cost more in numpy calls), a replay's ~0.5 µs each
        for k, t in enumerate(listed):
            buffer += pack(_MESSAGE, length, channel_id, (first_sequence + k) & 0xFFFFFFFF, t, t)
            buffer += data[k * size : (k + 1) * size]
        first, last = min(listed), max(listed)
        chunk.note_times(first, last, n)
        self._count(channel_id, first, last, n)
        self._maybe_finalize_chunk()

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand the bytes to the stream's OS file."""
        self._finalize_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary and the footer (the stream stays open)."""
        self._finalize_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._stream.tell()
        summary: Any = RecordBuilder()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._counts),
        )
        groups: list[tuple[Opcode, Sequence[McapRecord]]] = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, []),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=summary.count - group_start,
                )
            )
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(data)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, crc)
        self._stream.write(data)
        self._write_record(
            Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc)
        )
        self._stream.write(MAGIC)
        self._stream.flush()

    # -- internals -------------------------------------------------------------------------
    def _count(self, channel_id: int, first: int, last: int, n: int) -> None:
        if self._message_count == 0:
            self._start_time, self._end_time = first, last
        else:
            self._start_time = min(self._start_time, first)
            self._end_time = max(self._end_time, last)
        self._message_count += n
        self._counts[channel_id] += n

    def _write_record(self, record: McapRecord) -> int:
        record.write(self._builder)
        data = self._builder.end()
        self._stream.write(data)
        return len(data)

    def _maybe_finalize_chunk(self) -> None:
        if len(self._chunk.buffer) >= self._chunk_size:
            self._finalize_chunk()

    def _finalize_chunk(self) -> None:
        chunk = self._chunk
        if chunk.messages == 0:
            return
        records = bytes(chunk.buffer)
        if self._zstd is not None:
            compression, data = "zstd", self._zstd.compress(records)
        elif self._compression == "lz4":
            import lz4.frame  # type: ignore[import-not-found,import-untyped,unused-ignore]

            compression, data = "lz4", bytes(lz4.frame.compress(records))
        else:
            compression, data = "", records
        start = self._stream.tell()
        length = self._write_record(
            Chunk(
                compression=compression,
                data=data,
                message_start_time=chunk.start_time,
                message_end_time=chunk.end_time,
                uncompressed_crc=zlib.crc32(records),
                uncompressed_size=len(records),
            )
        )
        index_start = self._stream.tell()
        index_offsets: dict[int, int] = {}
        parts: list[bytes] = []
        position = index_start
        for channel_id in chunk.index:
            body = chunk.index_bytes(channel_id)
            head = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel_id, len(body))
            index_offsets[channel_id] = position
            parts += (head, body)
            position += len(head) + len(body)
        self._stream.write(b"".join(parts))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.start_time,
                message_end_time=chunk.end_time,
                chunk_start_offset=start,
                chunk_length=length,
                message_index_offsets=index_offsets,
                message_index_length=position - index_start,
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=len(records),
            )
        )
        self._chunk = _OpenChunk()


def _payload_runs(payloads: npt.NDArray[np.uint8] | Sequence[bytes], n: int) -> list[tuple[int, int, bytes]]:
    """`payloads` as (count, size, concatenated bytes) of consecutive runs of one length (one run when
    they all have one length, as an (n, size) array's rows do)."""
    if isinstance(payloads, np.ndarray):
        if payloads.dtype != np.uint8 or payloads.ndim != 2 or payloads.shape[0] != n:
            shape = f"{payloads.dtype}{payloads.shape}"
            raise ValueError(f"payloads must be an ({n}, size) uint8 array, got {shape}")
        return [(n, int(payloads.shape[1]), payloads.tobytes())]
    if len(payloads) != n:
        raise ValueError(f"{n} log times but {len(payloads)} payloads")
    size = len(payloads[0])
    if all(len(p) == size for p in payloads):
        return [(n, size, b"".join(payloads))]
    runs, start = [], 0
    for k in range(1, n + 1):
        if k == n or len(payloads[k]) != len(payloads[start]):
            runs.append((k - start, len(payloads[start]), b"".join(payloads[start:k])))
            start = k
    return runs
