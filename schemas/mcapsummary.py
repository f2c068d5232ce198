"""An indexed MCAP file's summary section, with its chunk indexes parsed by `struct` in one loop.

A recording closes a chunk every few samples, so a five-minute trial's summary holds ~1500 chunk
indexes; the mcap library reads each field through a Python stream object (~12 us per index,
most of opening a trial). Here the chunk indexes are unpacked straight from the section's bytes
into the library's own `ChunkIndex` records, and the few other records go through the library's
readers, so callers get the same `Summary`. Anything unexpected returns None: the caller then
reads the summary with the library, which reports a damaged file exactly as before.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

MAGIC_SIZE = 8
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, CRC
_OTHER: dict[int, Callable[[ReadDataStream], Any]] = {
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.METADATA_INDEX: MetadataIndex.read,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
}
_HEAD = struct.Struct("<BQ")
_CHUNK_INDEX = struct.Struct("<QQQQI")  # start and end time, chunk offset and length, map bytes
_OFFSET = struct.Struct("<HQ")
_TAIL = struct.Struct("<QI")  # message index length, compression name length


def _chunk_index(data: bytes, pos: int, end: int) -> ChunkIndex:
    if pos + _CHUNK_INDEX.size > end:
        raise ValueError("malformed chunk index")
    start_time, end_time, offset, length, map_bytes = _CHUNK_INDEX.unpack_from(data, pos)
    pos += _CHUNK_INDEX.size
    if map_bytes % _OFFSET.size or pos + map_bytes > end:
        raise ValueError("malformed chunk index")
    offsets = dict(_OFFSET.iter_unpack(data[pos : pos + map_bytes]))
    pos += map_bytes
    if pos + _TAIL.size > end:
        raise ValueError("malformed chunk index")
    index_length, name_length = _TAIL.unpack_from(data, pos)
    pos += _TAIL.size
    if pos + name_length + 16 > end:
        raise ValueError("malformed chunk index")
    compression = data[pos : pos + name_length].decode()
    compressed, uncompressed = struct.unpack_from("<QQ", data, pos + name_length)
    return ChunkIndex(
        message_start_time=start_time,
        message_end_time=end_time,
        chunk_start_offset=offset,
        chunk_length=length,
        message_index_offsets=offsets,
        message_index_length=index_length,
        compression=compression,
        compressed_size=compressed,
        uncompressed_size=uncompressed,
    )


def read_summary(stream: BinaryIO, size: int) -> Summary | None:
    """The summary of the MCAP file `stream` of `size` bytes, or None if it cannot say."""
    try:
        if size < 2 * MAGIC_SIZE + FOOTER_SIZE:
            return None
        footer_at = size - MAGIC_SIZE - FOOTER_SIZE
        stream.seek(footer_at)
        footer = stream.read(FOOTER_SIZE)
        opcode, length = _HEAD.unpack_from(footer)
        (summary_start,) = struct.unpack_from("<Q", footer, _HEAD.size)
        if opcode != Opcode.FOOTER or length != FOOTER_SIZE - _HEAD.size or not 0 < summary_start < footer_at:
            return None
        stream.seek(summary_start)
        data = stream.read(footer_at - summary_start)
        return _records(data)
    except (McapError, struct.error, ValueError, UnicodeDecodeError, EOFError, KeyError, OSError):
        return None


def _records(data: bytes) -> Summary | None:
    summary = Summary()
    pos = 0
    while pos < len(data):
        opcode, length = _HEAD.unpack_from(data, pos)
        body, end = pos + _HEAD.size, pos + _HEAD.size + length
        if end > len(data):
            return None
        if opcode == Opcode.CHUNK_INDEX:
            summary.chunk_indexes.append(_chunk_index(data, body, end))
        elif opcode in _OTHER:
            record = _OTHER[opcode](ReadDataStream(io.BytesIO(data[body:end])))
            if isinstance(record, Schema):
                summary.schemas[record.id] = record
            elif isinstance(record, Channel):
                summary.channels[record.id] = record
            elif isinstance(record, Statistics):
                summary.statistics = record
            elif isinstance(record, MetadataIndex):
                summary.metadata_indexes.append(record)
            elif isinstance(record, AttachmentIndex):
                summary.attachment_indexes.append(record)
        elif opcode != Opcode.SUMMARY_OFFSET:
            return None  # not a summary record: let the library decide what this file is
        pos = end
    return summary


def read_metadata(stream: BinaryIO, summary: Summary, record_size_limit: int) -> Iterator[Metadata]:
    """The metadata records the summary's metadata indexes point at (as the library reads them)."""
    for index in summary.metadata_indexes:
        stream.seek(index.offset)
        record = next(StreamReader(stream, skip_magic=True, record_size_limit=record_size_limit).records)
        if not isinstance(record, Metadata):
            raise McapError(f"expected a metadata record at byte {index.offset}, got {type(record).__name__}")
        yield record
