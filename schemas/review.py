"""Marking a finished trial good or bad: its `review` record, written by rewriting the file.

An MCAP file is append-only and ends in a summary that indexes every record, so a metadata record
cannot be added in place. `mark_trial` copies every record into a new file beside the trial and
replaces the trial with it (`os.replace`, after an fsync): a reader sees the old file or the new
one, never a mix, and a failure (a full disk, a damaged chunk, a signal) removes the copy and
leaves the trial untouched. Copied: the header, every schema and channel (channel metadata
included), every message with its log time, publish time and sequence in file order, every
attachment and every metadata record but an earlier `review`; chunks are compressed as the
original's were. Indexes, statistics and the summary are written anew.
"""

from __future__ import annotations

import contextlib
import getpass
import logging
import os
import tempfile
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO

from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from schemas.errors import TrialError, TrialFormatError
from schemas.metadata import Review
from schemas.reader import TrialReader
from schemas.scan import READ_ERRORS, RECORD_SIZE_LIMIT
from schemas.writer import PARTIAL_SUFFIX

log = logging.getLogger(__name__)

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
_TEMP_SUFFIX = ".marking"  # not *.mcap: nothing that looks for trials picks a left-over copy up


def read_review(path: Path | str) -> Review | None:
    """The trial's `review` record (None: never marked)."""
    with TrialReader(path) as reader:
        return reader.review


def new_review(verdict: str, note: str = "") -> Review:
    """A review made now by the current user (MetadataError for a verdict other than good/bad)."""
    return Review(
        verdict=verdict,
        note=note,
        marked_at=datetime.now(UTC).isoformat(timespec="seconds"),
        marked_by=_user(),
    )


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name and no passwd entry (a bare container)
        return ""


def mark_trial(path: Path | str, verdict: str, note: str = "") -> Review:
    """Mark a finished trial `good` or `bad` with `note`; any earlier review is replaced.

    TrialError (one line) for an unfinished (`.partial`), unreadable or damaged file, or one that
    cannot be rewritten (a full disk): the trial is then left as it was.
    """
    review = new_review(verdict, note)
    write_review(Path(path), review)
    return review


def write_review(path: Path, review: Review) -> None:
    """Rewrite `path` atomically with `review` as its `review` record."""
    target = _check_markable(path)
    compression = _compression_of(target)
    st = target.stat()
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=_TEMP_SUFFIX)
    temp = Path(name)
    try:
        with os.fdopen(fd, "wb") as out:
            os.fchmod(out.fileno(), st.st_mode & 0o777)  # the trial's permissions, not mkstemp's 0600
            _copy(target, out, compression, review)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, target)
    except BaseException as exc:
        temp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise TrialError(f"cannot mark {path}: {exc.strerror or exc}; the trial is unchanged") from exc
        raise
    _sync_dir(target.parent)
    log.info("marked %s %s", target, review.verdict)


def _check_markable(path: Path) -> Path:
    """The real file to rewrite: a finished, readable slipkit trial."""
    if path.name.endswith(PARTIAL_SUFFIX):
        raise TrialError(
            f"{path} is an unfinished recording; recover it first (`slipkit recover {path}`), "
            "then mark the recovered trial"
        )
    with TrialReader(path) as reader:  # refuses what is not a trial, with the reason
        if not reader.finished or reader.torn_tail:
            raise TrialError(f"{path} is not a finished trial file (no index); recover it first")
        _ = reader.review  # an invalid earlier review is refused (MetadataError) too
    return path.resolve()  # a symbolic link: the file it names is rewritten, the link kept


def _compression_of(path: Path) -> CompressionType:
    """The compression of the trial's first chunk (zstd when it has none)."""
    with path.open("rb") as src:
        for record in _records(src, path):
            if isinstance(record, Chunk):
                found = _COMPRESSION.get(record.compression)
                if found is None:
                    raise TrialFormatError(f"{path}: unknown chunk compression {record.compression!r}")
                return found
    return CompressionType.ZSTD


def _records(src: BinaryIO, path: Path) -> Iterator[Any]:
    """The data section's records, chunks whole (CRC-checked by `_copy`), up to DataEnd."""
    try:
        reader = StreamReader(src, emit_chunks=True, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT)
        for record in reader.records:
            if isinstance(record, DataEnd | Footer):  # the summary repeats schemas and channels
                return
            yield record
    except READ_ERRORS as exc:
        raise TrialFormatError(f"{path}: cannot be read whole ({exc}); not marked") from exc


def _copy(path: Path, out: BinaryIO, compression: CompressionType, review: Review) -> None:
    writer: Any = Writer(out, compression=compression)  # the mcap writer is untyped
    copier = _Copier(writer)
    with path.open("rb") as src:
        for record in _records(src, path):
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
            elif isinstance(record, Chunk):
                for inner in _chunk_records(record, path):
                    copier.add(inner)
            else:
                copier.add(record)
    writer.add_metadata(Review.record_name, review.to_record())
    writer.finish()


def _chunk_records(chunk: Chunk, path: Path) -> list[Any]:
    try:
        return list(breakup_chunk(chunk, validate_crc=True))
    except READ_ERRORS as exc:
        raise TrialFormatError(
            f"{path}: a chunk ({chunk.message_start_time} .. {chunk.message_end_time} ns) is damaged "
            f"({exc}); not marked"
        ) from exc


class _Copier:
    """Writes each record of the source as it is met, schemas and channels under new ids (the
    writer numbers them itself; sequential in the source, they keep their numbers)."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self.schema_ids: dict[int, int] = {0: 0}  # 0: a channel without a schema
        self.channel_ids: dict[int, int] = {}

    def add(self, record: object) -> None:
        if isinstance(record, Schema) and record.id not in self.schema_ids:
            self.schema_ids[record.id] = self.writer.register_schema(
                record.name, record.encoding, record.data
            )
        elif isinstance(record, Channel) and record.id not in self.channel_ids:
            self.channel_ids[record.id] = self.writer.register_channel(
                record.topic, record.message_encoding, self._schema(record), dict(record.metadata)
            )
        elif isinstance(record, Message):
            self.writer.add_message(
                self._channel(record.channel_id), record.log_time, record.data, record.publish_time,
                record.sequence,
            )  # fmt: skip
        elif isinstance(record, Attachment):
            self.writer.add_attachment(
                record.create_time, record.log_time, record.name, record.media_type, record.data
            )
        elif isinstance(record, Metadata) and record.name != Review.record_name:
            self.writer.add_metadata(record.name, dict(record.metadata))

    def _schema(self, channel: Channel) -> int:
        if channel.schema_id not in self.schema_ids:
            raise TrialFormatError(f"channel {channel.topic} before its schema {channel.schema_id}")
        return self.schema_ids[channel.schema_id]

    def _channel(self, source_id: int) -> int:
        if source_id not in self.channel_ids:
            raise TrialFormatError(f"a message on channel {source_id} before its channel record")
        return self.channel_ids[source_id]


def _sync_dir(folder: Path) -> None:
    """Make the rename durable (a power cut after it must not bring the old file back)."""
    with contextlib.suppress(OSError):  # not every file system lets a directory be opened
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


__all__ = ["mark_trial", "new_review", "read_review", "write_review"]
