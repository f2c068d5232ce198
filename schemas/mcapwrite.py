"""A chunked, indexed MCAP writer with a batch path: many messages of one channel in one call.

`mcap.writer.Writer` builds every message record with several Python calls (~8 µs each); a
replayed import writes tens of thousands a second, so this writer packs a message record with one
`struct` call and a batch of equal-sized payloads as one numpy structured array. Everything else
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
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel, entries byte length


def _message_dtype(size: int) -> np.dtype[Any]:
    return np.dtype(
        [
            ("opcode", "u1"),
            ("length", "<u8"),
            ("channel", "<u2"),
            ("sequence", "<u4"),
            ("log_time", "<u8"),
            ("publish_time", "<u8"),
            ("data", "u1", (size,)),
        ]
    )


class _OpenChunk:
    """The records of the chunk being built and, per channel, its (log time, offset) entries."""

    def __init__(self) -> None:
        self.buffer = bytearray()
        # per channel, in insertion order: (k, 2) arrays from batches, flat [t, offset, ...] lists
        self.index: dict[int, list[npt.NDArray[np.uint64] | list[int]]] = {}
        self.start_time = 0
        self.end_time = 0
        self.messages = 0

    def note_times(self, first: int, last: int, count: int) -> None:
        self.start_time = first if self.messages == 0 else min(self.start_time, first)
        self.end_time = last if self.messages == 0 else max(self.end_time, last)
        self.messages += count

    def add_entry(self, channel_id: int, log_time: int, offset: int) -> None:
        pieces = self.index.setdefault(channel_id, [])
        if pieces and isinstance(pieces[-1], list):
            pieces[-1] += (log_time, offset)
        else:
            pieces.append([log_time, offset])

    def add_entries(self, channel_id: int, log_times: npt.NDArray[np.uint64], offsets: Any) -> None:
        entries = np.empty((log_times.size, 2), dtype="<u8")
        entries[:, 0] = log_times
        entries[:, 1] = offsets
        self.index.setdefault(channel_id, []).append(entries)

    def index_bytes(self, channel_id: int) -> bytes:
        return b"".join(
            p.tobytes() if isinstance(p, np.ndarray) else struct.pack(f"<{len(p)}Q", *p)
            for p in self.index[channel_id]
        )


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
        self._dtypes: dict[int, np.dtype[Any]] = {}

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
    def add_message(self, channel_id: int, *, sequence: int, log_time: int, data: bytes) -> None:
        """One message (log time = publish time)."""
        chunk = self._chunk
        offset = len(chunk.buffer)
        chunk.buffer += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, log_time
        )
        chunk.buffer += data
        chunk.add_entry(channel_id, log_time, offset)
        chunk.note_times(log_time, log_time, 1)
        self._count(channel_id, log_time, log_time, 1)
        self._maybe_finalize_chunk()

    def add_messages(
        self,
        channel_id: int,
        *,
        first_sequence: int,
        log_times: npt.NDArray[np.int64] | Sequence[int],
        payloads: npt.NDArray[np.uint8] | Sequence[bytes],
    ) -> None:
        """Messages of one channel in one call: `payloads` is an (N, size) uint8 array or N bytes."""
        times = np.asarray(log_times, dtype=np.uint64)
        n = int(times.size)
        if n == 0:
            return
        rows = _as_rows(payloads, n)
        if rows is None:  # payloads of different lengths: one record at a time
            for k, (t, data) in enumerate(zip(times.tolist(), payloads, strict=True)):
                self.add_message(channel_id, sequence=first_sequence + k, log_time=t, data=bytes(data))
            return
        size = rows.shape[1]
        dtype = self._dtypes.get(size)
        if dtype is None:
            dtype = self._dtypes[size] = _message_dtype(size)
        records = np.empty(n, dtype=dtype)
        records["opcode"] = Opcode.MESSAGE
        records["length"] = _MESSAGE_FIXED + size
        records["channel"] = channel_id
        records["sequence"] = (first_sequence + np.arange(n, dtype=np.uint64)) & 0xFFFFFFFF
        records["log_time"] = times
        records["publish_time"] = times
        records["data"] = rows
        chunk = self._chunk
        base = len(chunk.buffer)
        chunk.buffer += records.tobytes()
        chunk.add_entries(channel_id, times, base + np.arange(n, dtype=np.uint64) * dtype.itemsize)
        first, last = int(times.min()), int(times.max())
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


def _as_rows(payloads: npt.NDArray[np.uint8] | Sequence[bytes], n: int) -> npt.NDArray[np.uint8] | None:
    """`payloads` as an (n, size) uint8 array; None when their lengths differ."""
    if isinstance(payloads, np.ndarray):
        if payloads.dtype != np.uint8 or payloads.ndim != 2 or payloads.shape[0] != n:
            shape = f"{payloads.dtype}{payloads.shape}"
            raise ValueError(f"payloads must be an ({n}, size) uint8 array, got {shape}")
        return payloads
    if len(payloads) != n:
        raise ValueError(f"{n} log times but {len(payloads)} payloads")
    size = len(payloads[0])
    if any(len(p) != size for p in payloads):
        return None
    return np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(n, size)
