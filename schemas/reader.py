"""TrialReader: metadata, topic summaries and per-stream DataFrames of one trial file.

A finished file is read through its summary and indexes (the fast, vectorised path); an unfinished
`.partial` is read by a linear scan that stops at the first torn record. Either way a file that
is not a slipkit trial is refused with a one-line reason.

Data is trusted only as far as the file vouches for it: every chunk read is checked against its
CRC (a damaged one is refused, or with `skip_damaged` left out and listed), and every channel is
decoded by the message definition embedded in the file (`schemas.embedded`), mapped by field name
onto today's columns when it differs from today's.
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self, TypeVar

import numpy as np
import numpy.typing as npt
import polars as pl
from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Metadata, Schema

from schemas.closing import ClosesOnExit
from schemas.codec import decode_generic, decode_rows
from schemas.embedded import Definition, definition, missing_fields, to_current
from schemas.errors import MetadataError, NotATrialError, SchemaMismatchError, TrialError, TrialFormatError
from schemas.layout import NotFixedLayout
from schemas.mcapindex import (
    ChunkDamagedError,
    DamagedChunk,
    IndexReadError,
    VariableLength,
    channel_bytes,
    chunk_messages,
    chunk_payload,
    message_index_count,
)
from schemas.mcapsummary import read_metadata, read_summary
from schemas.metadata import (
    Calibration,
    ContactInfo,
    DetectorInfo,
    MetadataRecord,
    Review,
    RigInfo,
    SoftwareInfo,
    TimingReport,
    TrialInfo,
)
from schemas.scan import MAGIC, READ_ERRORS, RECORD_SIZE_LIMIT, LinearScan, RawMessage, check_trial_path
from schemas.writer import PROFILE

log = logging.getLogger(__name__)

R = TypeVar("R", bound=MetadataRecord)


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of the file."""

    channel_id: int
    topic: str
    typename: str
    schema_encoding: str
    message_encoding: str
    schema_data: bytes = b""  # the embedded definition (ros2msg text) of `typename`


class TrialReader(ClosesOnExit):
    """Reads one trial file. Use as a context manager.

    A chunk that fails its CRC (or does not decompress) raises TrialFormatError when its messages
    are read; with `skip_damaged` its messages are left out instead and `skipped_chunks` names it.
    `damaged_chunks()` checks every chunk.
    """

    def __init__(self, path: Path | str, *, require_trial: bool = True, skip_damaged: bool = False) -> None:
        self.path = Path(path)
        self.require_trial = require_trial
        self.skip_damaged = skip_damaged
        self._file: Any = None
        self._bytes: bytes | None = None
        self._payloads: dict[int, bytes] = {}  # checked chunk records, while open (each read once)
        self._joined: dict[tuple[int, ...], npt.NDArray[np.uint8]] = {}  # see channel_bytes
        self.finished = False
        self.profile = ""
        self.channels: dict[str, ChannelInfo] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._summary: Any = None
        self.torn_tail = False
        self.scan_stopped = ""  # why a linear scan ended early ("" when it did not)
        self.skipped_chunks: set[int] = set()  # offsets of damaged chunks left out so far
        self._scan_damage: list[DamagedChunk] = []
        self._scan_chunks = 0
        self._damaged: list[DamagedChunk] | None = None

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> Self:
        check_trial_path(self.path)
        self._file = self.path.open("rb")
        try:
            size = self.path.stat().st_size
            self._file.seek(max(size - len(MAGIC), 0))
            self.finished = size > 2 * len(MAGIC) and self._file.read() == MAGIC
            self._file.seek(0)
            if self.finished:
                self._open_indexed()
            else:
                self._scan()
        except BaseException:
            self.close()
            raise
        if self.require_trial:
            if self.profile != PROFILE:
                raise NotATrialError(
                    f"{self.path}: MCAP profile is {self.profile!r}, not a slipkit trial ('ros2')"
                )
            if "trial" not in self.metadata:
                raise NotATrialError(f"{self.path}: no 'trial' metadata; not a slipkit trial")
        return self

    def close(self) -> None:
        self._bytes = None
        self._payloads = {}
        self._joined = {}
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> Self:
        return self.open()

    def _open_indexed(self) -> None:
        try:
            self._file.seek(0)
            reader = SeekingReader(self._file, record_size_limit=RECORD_SIZE_LIMIT)
            self.profile = reader.get_header().profile
            self._summary = read_summary(self._file, os.fstat(self._file.fileno()).st_size)
            if self._summary is not None:
                records = read_metadata(self._file, self._summary, RECORD_SIZE_LIMIT)
            else:  # the library reads it, and judges a damaged one, as it always did
                self._summary = reader.get_summary()
                records = reader.iter_metadata()
            if self._summary is None:
                raise TrialFormatError(f"{self.path}: finished MCAP file without a summary")
            for metadata in records:
                self.metadata[metadata.name] = dict(metadata.metadata)
        except READ_ERRORS as exc:
            log.info("indexed read of %s failed (%s); scanning linearly", self.path, exc)
            self.finished = False
            self._summary = None
            self.metadata.clear()
            self._scan()
            return
        for channel in self._summary.channels.values():
            schema = self._summary.schemas.get(channel.schema_id)
            self.channels[channel.topic] = _channel_info(channel, schema)

    def _linear(self, channel_ids: set[int] | None = None, *, tolerant: bool = True) -> LinearScan:
        """A linear pass over the file; damaged chunks are noted (`tolerant`) or go to _on_damage."""
        size = os.fstat(self._file.fileno()).st_size
        return LinearScan(
            self._file, size, RECORD_SIZE_LIMIT, channel_ids, None if tolerant else self._on_damage
        )

    def _scan(self) -> None:
        """Linear scan of an unfinished file: header, channels, metadata up to the torn tail."""
        schemas: dict[int, Schema] = {}
        scan = self._linear(set())  # no messages: definitions and metadata only
        for record in scan:
            if isinstance(record, Header):
                self.profile = record.profile
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels.setdefault(record.topic, _channel_info(record, schemas.get(record.schema_id)))
            elif isinstance(record, Metadata):
                self.metadata[record.name] = dict(record.metadata)
        self._scan_damage, self._scan_chunks = scan.damaged, scan.chunks
        if scan.stopped:
            self.torn_tail = True
            self.scan_stopped = scan.stopped
            log.info("%s: linear scan stopped early (%s)", self.path, scan.stopped)
        if not self.profile and not self.channels:
            why = f": {scan.stopped}" if scan.stopped else ""
            raise TrialFormatError(f"{self.path}: unreadable MCAP data (no header record{why})")

    # -- metadata --------------------------------------------------------------------------
    def record(self, cls: type[R]) -> R | None:
        """One metadata record as its dataclass, or None when absent."""
        raw = self.metadata.get(cls.record_name)
        return None if raw is None else cls.from_record(raw)

    @property
    def trial(self) -> TrialInfo:
        info = self.record(TrialInfo)
        if info is None:
            raise NotATrialError(f"{self.path}: no 'trial' metadata")
        return info

    @property
    def rig(self) -> RigInfo | None:
        return self.record(RigInfo)

    @property
    def calibration(self) -> Calibration | None:
        return self.record(Calibration)

    @property
    def contact(self) -> ContactInfo | None:
        """How the trial's contact is decided (None: a trial from before issue 14)."""
        return self.record(ContactInfo)

    @property
    def detector(self) -> DetectorInfo | None:
        """The detector that ran live beside the recording (None: none did)."""
        return self._informational(DetectorInfo)

    @property
    def review(self) -> Review | None:
        """The operator's verdict (`slipkit mark`; None: the trial was never marked)."""
        return self.record(Review)

    @property
    def software(self) -> SoftwareInfo | None:
        return self._informational(SoftwareInfo)

    @property
    def timing(self) -> TimingReport | None:
        return self._informational(TimingReport)

    def _informational(self, cls: type[R]) -> R | None:
        """A record nothing is computed from: an invalid one is a warning, not a failure."""
        try:
            return self.record(cls)
        except MetadataError as exc:
            log.warning("%s: ignoring the '%s' metadata: %s", self.path.name, cls.record_name, exc)
            return None

    # -- damage ----------------------------------------------------------------------------
    def _on_damage(self, exc: ChunkDamagedError) -> None:
        if not self.skip_damaged:
            raise TrialFormatError(
                f"{self.path}: {exc}; its messages cannot be trusted (`slipkit info` lists the "
                "damaged chunks; `slipkit export` leaves them out)"
            ) from exc
        if exc.offset not in self.skipped_chunks:
            log.info("%s: leaving out %s", self.path, exc)
        self.skipped_chunks.add(exc.offset)

    @property
    def chunk_count(self) -> int:
        """Chunks in the file (those the linear scan met, for an unindexed file)."""
        if self._summary is not None:
            return len(self._summary.chunk_indexes)
        return self._scan_chunks

    def damaged_chunks(self) -> list[DamagedChunk]:
        """Every chunk that fails its CRC or does not decompress (each chunk is read once)."""
        if self._damaged is None:
            if self._summary is None or not self._summary.chunk_indexes:
                self._damaged = list(self._scan_damage)
            else:
                self._damaged = [d for d in map(self._check_chunk, self._summary.chunk_indexes) if d]
        return self._damaged

    def _check_chunk(self, index: Any) -> DamagedChunk | None:
        if index.chunk_start_offset in self._payloads:
            return None  # read and checked already
        try:
            self._read_chunk(index)
        except (IndexReadError, OSError) as exc:
            reason = exc.reason if isinstance(exc, ChunkDamagedError) else f"is unreadable ({exc})"
            return DamagedChunk(
                index.chunk_start_offset,
                reason,
                index.message_start_time,
                index.message_end_time,
                self._chunk_contents(index),
            )
        return None

    def _read_chunk(self, index: Any) -> bytes:
        """The decompressed, CRC-checked records of an indexed chunk (IndexReadError if unreadable)."""
        self._file.seek(index.chunk_start_offset)
        raw = memoryview(self._file.read(index.chunk_length))
        return chunk_payload(raw, 0, verify_crc=True, at=index.chunk_start_offset)

    def _chunk_contents(self, index: Any) -> tuple[tuple[str, int], ...]:
        """(topic, messages) in a chunk, from its message indexes."""
        topics = {c.channel_id: c.topic for c in self.channels.values()}
        out: list[tuple[str, int]] = []
        for channel_id, offset in sorted(index.message_index_offsets.items()):
            self._file.seek(offset)
            head = self._file.read(15)
            try:
                (length,) = struct.unpack_from("<I", head, 11)
                self._file.seek(offset)
                count = message_index_count(memoryview(self._file.read(15 + length)), 0)
            except (struct.error, IndexReadError):
                continue
            if count:
                out.append((topics.get(channel_id, f"channel {channel_id}"), count))
        return tuple(sorted(out))

    def indexed_view(self) -> tuple[memoryview, Any] | None:
        """(file bytes, MCAP summary) of a finished, indexed file; None for a partial one."""
        if self.finished and self._summary is not None:
            if self._bytes is None:
                self._file.seek(0)
                self._bytes = self._file.read()
            return memoryview(self._bytes), self._summary
        return None

    def iter_raw(self) -> Iterator[tuple[int, int, bytes]]:
        """(log time, channel id, CDR bytes) of every message in file order."""
        return self._iter_raw()

    def message_counts(self) -> dict[str, int]:
        """Messages per topic (from the statistics when finished, else by scanning)."""
        if self._summary is not None and self._summary.statistics is not None:
            counts = self._summary.statistics.channel_message_counts
            return {topic: int(counts.get(info.channel_id, 0)) for topic, info in self.channels.items()}
        counts_by_id: dict[int, int] = {}
        for _, channel_id, _ in self._iter_raw():
            counts_by_id[channel_id] = counts_by_id.get(channel_id, 0) + 1
        return {topic: counts_by_id.get(info.channel_id, 0) for topic, info in self.channels.items()}

    # -- messages --------------------------------------------------------------------------
    def _iter_raw(self, channel_ids: set[int] | None = None) -> Iterator[tuple[int, int, bytes]]:
        """(log time, channel id, data) in file order; stops quietly at a torn tail."""
        if self.finished and self._summary is not None and self._summary.chunk_indexes:
            yield from self._iter_chunks(channel_ids)
            return
        scan = self._linear(channel_ids, tolerant=False)
        for item in scan:
            if isinstance(item, RawMessage):
                yield item.log_time, item.channel_id, item.data
        if scan.stopped:
            if self.finished:
                raise TrialFormatError(f"{self.path}: damaged data ({scan.stopped})")
            self.torn_tail = True

    def _iter_chunks(self, channel_ids: set[int] | None) -> Iterator[tuple[int, int, bytes]]:
        """The messages of an indexed file, chunk by chunk (each checked against its CRC)."""
        for index in sorted(self._summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            held = index.message_index_offsets
            if channel_ids is not None and held and not channel_ids & held.keys():
                continue
            try:
                messages = chunk_messages(index.chunk_start_offset, self._read_chunk(index), channel_ids)
            except ChunkDamagedError as exc:
                self._on_damage(exc)
                continue
            except (IndexReadError, OSError) as exc:
                raise TrialFormatError(
                    f"{self.path}: damaged index ({exc}); `slipkit recover` may salvage the complete chunks"
                ) from exc
            yield from messages

    def _channel(self, topic: str) -> ChannelInfo:
        info = self.channels.get(topic)
        if info is None:
            known = ", ".join(sorted(self.channels)) or "none"
            raise TrialError(f"{self.path}: no topic {topic} (topics: {known})")
        if info.message_encoding != "cdr" or not info.typename:
            raise TrialFormatError(f"{self.path}: {topic} has unsupported type {info.typename or '?'}")
        return info

    def definition(self, topic: str) -> Definition:
        """The message definition `topic` is decoded by: the one embedded in the file."""
        info = self._channel(topic)
        try:
            return definition(info.typename, info.schema_encoding, info.schema_data)
        except TrialFormatError as exc:
            raise TrialFormatError(f"{self.path}: {info.topic}: {exc}") from exc

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(log time ns, deserialised message) for every message of a topic, in file order.

        The messages are instances of the file's own definition of the type (see `definition`).
        """
        info, found = self._channel(topic), self.definition(topic)
        for log_time, _, data in self._iter_raw({info.channel_id}):
            yield log_time, self._deserialize(info, found, data)

    def _deserialize(self, info: ChannelInfo, found: Definition, data: bytes) -> Any:
        try:
            return found.store.deserialize_cdr(bytes(data), info.typename)
        except Exception as exc:  # rosbags raises SerdeError, or the codec's own errors on garbage
            raise TrialFormatError(f"{self.path}: a damaged {info.topic} message ({exc})") from exc

    def frame(self, topic: str, *, vectorised: bool = True) -> pl.DataFrame:
        """One stream as a DataFrame: `log_time_ns` then the flattened message fields.

        The columns are today's (see `schemas.codec`) whatever definition the file was written
        with: fields are matched by name; SchemaMismatchError if the file lacks one.
        """
        info, found = self._channel(topic), self.definition(topic)
        missing = missing_fields(found)
        if missing:  # refused before decoding anything: nothing of today's layout is guessed
            raise SchemaMismatchError(
                f"{self.path}: {topic} was written with another definition of {info.typename}, "
                f"which lacks today's field(s) {', '.join(missing)}; refusing to read it as today's"
            )
        view = self.indexed_view() if vectorised else None
        decoded: tuple[Any, dict[str, pl.Series]] | None = None
        if view is not None:
            try:
                data = channel_bytes(
                    view[0],
                    view[1].chunk_indexes,
                    info.channel_id,
                    self._on_damage,
                    payloads=self._payloads,
                    joined=self._joined,
                )
                if len(data.log_time_ns) == 0:
                    return pl.DataFrame({"log_time_ns": pl.Series([], dtype=pl.Int64)})
                decoded = data.log_time_ns, decode_rows(info.typename, data.rows, found.store)
            except (VariableLength, NotFixedLayout) as exc:
                log.debug("%s: generic decode (%s)", topic, exc or "variable length")
            except IndexReadError as exc:
                log.warning("%s: index unusable (%s); decoding per message", self.path, exc)
        if decoded is None:
            decoded = self._columns_generic(info, found)
            if decoded is None:
                return pl.DataFrame({"log_time_ns": pl.Series([], dtype=pl.Int64)})
        times, columns = decoded
        if not found.current and found.known:
            try:
                columns = to_current(columns, info.typename)
            except SchemaMismatchError as exc:
                raise SchemaMismatchError(
                    f"{self.path}: {topic} was written with another definition of {info.typename}, "
                    f"which {exc}; refusing to read it as today's"
                ) from exc
        return pl.DataFrame([pl.Series("log_time_ns", times, pl.Int64), *columns.values()])

    def _columns_generic(
        self, info: ChannelInfo, found: Definition
    ) -> tuple[list[int], dict[str, pl.Series]] | None:
        times: list[int] = []
        messages: list[object] = []
        for log_time, _, data in self._iter_raw({info.channel_id}):
            times.append(log_time)
            messages.append(self._deserialize(info, found, data))
        if not messages:
            return None
        return times, decode_generic(info.typename, messages, found.store)


def _channel_info(channel: Channel, schema: Schema | None) -> ChannelInfo:
    return ChannelInfo(
        channel.id,
        channel.topic,
        schema.name if schema else "",
        schema.encoding if schema else "",
        channel.message_encoding,
        bytes(schema.data) if schema else b"",
    )
