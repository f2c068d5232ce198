"""Recovery of an unfinished trial: every complete message of a `.partial` into a valid, indexed file.

The source is only read, never modified. Reading stops at the first torn or corrupt record; all
complete chunks before it (and their schemas, channels and metadata) are rewritten with a normal
writer, so the result has a summary and indexes like any finished trial.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from schemas.errors import TrialError, TrialExistsError, TrialFormatError
from schemas.reader import MAGIC, READ_ERRORS, RECORD_SIZE_LIMIT, check_trial_path
from schemas.writer import LIBRARY, PARTIAL_SUFFIX

log = logging.getLogger(__name__)


class NothingRecoverableError(TrialError):
    """The source holds no complete message: `slipkit recover` exits 1."""

    exit_code = 1


@dataclass(frozen=True)
class RecoveryReport:
    """What a recovery found and wrote."""

    source: Path
    output: Path
    messages: int
    per_topic: dict[str, int]
    first_log_time_ns: int | None
    last_log_time_ns: int | None
    complete: bool  # True: the source ended at a record boundary, nothing was dropped
    dropped_bytes: int
    reason: str  # why reading stopped, "" when complete

    @property
    def exit_code(self) -> int:
        """0 all complete messages recovered, 3 something lost (nothing recovered raises instead)."""
        return 0 if self.complete else 3


def default_output(source: Path) -> Path:
    """`NAME.mcap.partial` → `NAME.mcap`; anything else → `NAME.recovered.mcap`."""
    if source.name.endswith(".mcap" + PARTIAL_SUFFIX):
        return source.with_name(source.name.removesuffix(PARTIAL_SUFFIX))
    return source.with_name(source.stem + ".recovered.mcap")


class _Copier:
    """Re-registers schemas and channels in the output as they are met in the source."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.schema_ids: dict[int, int] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_ids: dict[int, int] = {}
        self.per_topic: dict[str, int] = {}
        self.messages = 0
        self.first: int | None = None
        self.last: int | None = None

    def add(self, record: object) -> None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            self._message(record)

    def _channel_id(self, source_id: int) -> int:
        known = self.channel_ids.get(source_id)
        if known is not None:
            return known
        channel = self.channels.get(source_id)
        if channel is None:
            raise TrialFormatError(f"message on channel {source_id} before its channel record")
        schema_id = 0
        if channel.schema_id:
            schema = self.schemas[channel.schema_id]
            if channel.schema_id not in self.schema_ids:
                self.schema_ids[channel.schema_id] = self.writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            schema_id = self.schema_ids[channel.schema_id]
        new_id: int = self.writer.register_channel(
            channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
        )
        self.channel_ids[source_id] = new_id
        return new_id

    def _message(self, message: Message) -> None:
        channel_id = self._channel_id(message.channel_id)
        self.writer.add_message(
            channel_id, message.log_time, message.data, message.publish_time, message.sequence
        )
        topic = self.channels[message.channel_id].topic
        self.per_topic[topic] = self.per_topic.get(topic, 0) + 1
        self.messages += 1
        self.first = message.log_time if self.first is None else min(self.first, message.log_time)
        self.last = message.log_time if self.last is None else max(self.last, message.log_time)


def recover(
    source: Path | str, output: Path | str | None = None, *, overwrite: bool = False
) -> RecoveryReport:
    """Copy every complete message (and the metadata) of `source` into a new indexed file."""
    source = Path(source)
    check_trial_path(source)
    out = Path(output) if output is not None else default_output(source)
    if out.resolve() == source.resolve():
        raise TrialError(f"refusing to recover {source} onto itself")
    if not out.parent.is_dir():
        raise TrialError(f"output directory {out.parent} does not exist")
    if out.exists() and not overwrite:
        raise TrialExistsError(f"{out} already exists; choose another output with -o")
    tmp = out.with_name(out.name + ".recovering")
    size = source.stat().st_size
    profile = ""
    consumed = 0
    reason = ""
    with source.open("rb") as src, tmp.open("wb") as dst:
        writer: Any = Writer(dst, compression=CompressionType.ZSTD)
        copier = _Copier(writer)
        metadata: list[Metadata] = []
        started = False
        reader = StreamReader(src, emit_chunks=True, validate_crcs=True, record_size_limit=RECORD_SIZE_LIMIT)
        try:
            for record in reader.records:
                if not started:
                    profile = getattr(record, "profile", "")
                    writer.start(profile=profile, library=f"{LIBRARY} recover")
                    started = True
                    consumed = src.tell()
                    continue
                if isinstance(record, Chunk):
                    for inner in breakup_chunk(record, validate_crc=True):
                        copier.add(inner)
                elif isinstance(record, Metadata):
                    metadata.append(record)
                elif isinstance(record, DataEnd | Footer):
                    break
                else:
                    copier.add(record)
                consumed = src.tell()
        except (*READ_ERRORS, TrialFormatError) as exc:
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if not started:
            writer.start(profile="", library=f"{LIBRARY} recover")
        for record in metadata:
            writer.add_metadata(record.name, dict(record.metadata))
        writer.add_metadata(
            "recovery",
            {
                "source": source.name,
                "messages": str(copier.messages),
                "dropped_bytes": str(max(size - consumed, 0)),
            },
        )
        writer.finish()
        dst.flush()
        os.fsync(dst.fileno())
    with source.open("rb") as src:
        src.seek(max(size - len(MAGIC), 0))
        ends_with_magic = src.read() == MAGIC
    if copier.messages == 0:
        # An empty NAME.mcap would read as a recorded trial (and `run --resume` would skip it).
        tmp.unlink()
        why = f" ({reason})" if reason else ""
        raise NothingRecoverableError(f"{source}: no complete message to recover{why}; nothing written")
    dropped = 0 if ends_with_magic and not reason else max(size - consumed, 0)
    complete = not reason or dropped == 0
    if overwrite and out.exists():
        os.replace(tmp, out)
    else:
        try:
            os.link(tmp, out)
        finally:
            os.unlink(tmp)
    report = RecoveryReport(
        source=source,
        output=out,
        messages=copier.messages,
        per_topic=copier.per_topic,
        first_log_time_ns=copier.first,
        last_log_time_ns=copier.last,
        complete=complete,
        dropped_bytes=dropped,
        reason="" if complete else reason,
    )
    log.info("recovered %d messages from %s into %s", report.messages, source, out)
    return report
