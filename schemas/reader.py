"""TrialReader: metadata, topic summaries and per-stream DataFrames of one trial file.

A finished file is read through its summary and indexes (the fast, vectorised path); an unfinished
`.partial` is read by a linear scan that stops at the first torn record. Either way a file that
is not a slipkit trial is refused with a one-line reason.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Self, TypeVar

import polars as pl
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Header, Metadata, Schema
from mcap.stream_reader import StreamReader

from schemas.codec import FixedLayout, NotFixedLayout, decode_generic
from schemas.errors import NotATrialError, TrialError, TrialFormatError
from schemas.mcapindex import IndexReadError, VariableLength, channel_bytes
from schemas.metadata import (
    Calibration,
    MetadataRecord,
    RigInfo,
    SoftwareInfo,
    TimingReport,
    TrialInfo,
)
from schemas.types import deserialize, typestore
from schemas.writer import PROFILE

log = logging.getLogger(__name__)

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 256 * 1024 * 1024  # a garbage length must not become a huge allocation
R = TypeVar("R", bound=MetadataRecord)
#: What the mcap readers raise on damaged or truncated data (mcap #1220: even MemoryError).
READ_ERRORS = (McapError, EOFError, ValueError, MemoryError, KeyError, OSError, IndexError, struct.error)


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of the file."""

    channel_id: int
    topic: str
    typename: str
    schema_encoding: str
    message_encoding: str


def check_trial_path(path: Path) -> None:
    """Refuse paths that cannot be a trial file, with the reason."""
    if not path.exists():
        raise TrialError(f"{path}: no such file")
    if path.is_dir():
        raise TrialError(f"{path}: is a directory, not a trial file")
    size = path.stat().st_size
    if size == 0:
        raise TrialFormatError(f"{path}: empty file")
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
    if head != MAGIC:
        raise TrialFormatError(f"{path}: not an MCAP file")


class TrialReader:
    """Reads one trial file. Use as a context manager."""

    def __init__(self, path: Path | str, *, require_trial: bool = True) -> None:
        self.path = Path(path)
        self.require_trial = require_trial
        self._file: Any = None
        self._bytes: bytes | None = None
        self.finished = False
        self.profile = ""
        self.channels: dict[str, ChannelInfo] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._summary: Any = None
        self.torn_tail = False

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
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _open_indexed(self) -> None:
        try:
            self._file.seek(0)
            reader = SeekingReader(self._file, record_size_limit=RECORD_SIZE_LIMIT)
            self.profile = reader.get_header().profile
            self._summary = reader.get_summary()
            if self._summary is None:
                raise TrialFormatError(f"{self.path}: finished MCAP file without a summary")
            for metadata in reader.iter_metadata():
                self.metadata[metadata.name] = dict(metadata.metadata)
        except READ_ERRORS as exc:
            log.info("indexed read of %s failed (%s); scanning linearly", self.path, exc)
            self.finished = False
            self._summary = None
            self.metadata.clear()
            self._scan()
            return
        for channel_id, channel in self._summary.channels.items():
            schema = self._summary.schemas.get(channel.schema_id)
            self.channels[channel.topic] = ChannelInfo(
                channel_id,
                channel.topic,
                schema.name if schema else "",
                schema.encoding if schema else "",
                channel.message_encoding,
            )

    def _scan(self) -> None:
        """Linear scan of an unfinished file: header, channels, metadata up to the torn tail."""
        self._file.seek(0)
        schemas: dict[int, Any] = {}
        try:
            for record in StreamReader(self._file, record_size_limit=RECORD_SIZE_LIMIT).records:
                if isinstance(record, Header):
                    self.profile = record.profile
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    self.channels.setdefault(
                        record.topic,
                        ChannelInfo(
                            record.id,
                            record.topic,
                            schema.name if schema else "",
                            schema.encoding if schema else "",
                            record.message_encoding,
                        ),
                    )
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
        except READ_ERRORS as exc:
            self.torn_tail = True
            log.info("%s: linear scan stopped at a damaged record (%s)", self.path, exc)
        if not self.profile and not self.channels:
            raise TrialFormatError(f"{self.path}: unreadable MCAP data (no header record)")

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
    def software(self) -> SoftwareInfo | None:
        return self.record(SoftwareInfo)

    @property
    def timing(self) -> TimingReport | None:
        return self.record(TimingReport)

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
        self._file.seek(0)
        reader: Any
        if self.finished:
            reader = SeekingReader(self._file, record_size_limit=RECORD_SIZE_LIMIT)
        else:
            reader = NonSeekingReader(self._file, record_size_limit=RECORD_SIZE_LIMIT)
        topics = None
        if channel_ids is not None:
            topics = [c.topic for c in self.channels.values() if c.channel_id in channel_ids]
        try:
            for _, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
                yield message.log_time, channel.id, message.data
        except READ_ERRORS as exc:
            if self.finished:
                raise TrialFormatError(f"{self.path}: damaged data ({exc})") from exc
            self.torn_tail = True

    def _channel(self, topic: str) -> ChannelInfo:
        info = self.channels.get(topic)
        if info is None:
            known = ", ".join(sorted(self.channels)) or "none"
            raise TrialError(f"{self.path}: no topic {topic} (topics: {known})")
        if info.message_encoding != "cdr" or info.typename not in typestore().fielddefs:
            raise TrialFormatError(f"{self.path}: {topic} has unsupported type {info.typename or '?'}")
        return info

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """(log time ns, deserialised message) for every message of a topic, in file order."""
        info = self._channel(topic)
        for log_time, _, data in self._iter_raw({info.channel_id}):
            yield log_time, self._deserialize(info, data)

    def _deserialize(self, info: ChannelInfo, data: bytes) -> Any:
        try:
            return deserialize(data, info.typename)
        except Exception as exc:  # rosbags raises SerdeError, or the codec's own errors on garbage
            raise TrialFormatError(f"{self.path}: a damaged {info.topic} message ({exc})") from exc

    def frame(self, topic: str, *, vectorised: bool = True) -> pl.DataFrame:
        """One stream as a DataFrame: `log_time_ns` then the flattened message fields."""
        info = self._channel(topic)
        view = self.indexed_view() if vectorised else None
        if view is not None:
            try:
                data = channel_bytes(view[0], view[1].chunk_indexes, info.channel_id)
                if len(data.log_time_ns) == 0:
                    return pl.DataFrame({"log_time_ns": pl.Series([], dtype=pl.Int64)})
                layout = FixedLayout.of(info.typename, bytes(data.rows[0]))
                columns = layout.decode(data.rows)
                return pl.DataFrame([pl.Series("log_time_ns", data.log_time_ns, pl.Int64), *columns.values()])
            except (VariableLength, NotFixedLayout) as exc:
                log.debug("%s: generic decode (%s)", topic, exc or "variable length")
            except IndexReadError as exc:
                log.warning("%s: index unusable (%s); decoding per message", self.path, exc)
        return self._frame_generic(info)

    def _frame_generic(self, info: ChannelInfo) -> pl.DataFrame:
        times: list[int] = []
        messages: list[object] = []
        for log_time, _, data in self._iter_raw({info.channel_id}):
            times.append(log_time)
            messages.append(self._deserialize(info, data))
        if not messages:
            return pl.DataFrame({"log_time_ns": pl.Series([], dtype=pl.Int64)})
        columns = decode_generic(info.typename, messages)
        return pl.DataFrame([pl.Series("log_time_ns", times, pl.Int64), *columns.values()])
