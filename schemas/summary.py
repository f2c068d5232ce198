"""What `slipkit info` reports about a trial: streams, rates, gaps, metadata and file health."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from schemas.embedded import missing_fields
from schemas.errors import MetadataError, TrialError, TrialFormatError
from schemas.mcapindex import IndexReadError, channel_log_times
from schemas.metadata import METADATA_TYPES
from schemas.reader import TrialReader
from schemas.topics import TOPIC_TYPES

GAP_FACTOR = 2.0  # an interval longer than this many median intervals counts as a gap


@dataclass(frozen=True)
class TopicSummary:
    """One stream of a trial."""

    topic: str
    typename: str
    messages: int
    duration_s: float
    rate_median_hz: float | None
    rate_min_hz: float | None
    rate_max_hz: float | None
    gaps: int
    longest_gap_s: float
    schema: str = "current"  # "current", "own" (decoded by the file's differing definition) or why not


@dataclass(frozen=True)
class TrialSummary:
    """A trial file at a glance."""

    path: str
    size_bytes: int
    health: str  # "finished", "partial" or "recovered"
    crc: str  # "ok", "failed (N chunks)", "not checked"
    torn_tail: bool
    topics: list[TopicSummary]
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    damaged_chunks: list[str] = field(default_factory=list)  # one line per chunk failing its CRC
    metadata_errors: list[str] = field(default_factory=list)  # invalid records, undecodable streams
    metadata_warnings: list[str] = field(default_factory=list)  # invalid informational records

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def problems(self) -> list[str]:
        """Why this file is not a sound trial (damaged chunks, invalid metadata); [] when it is."""
        return self.damaged_chunks + self.metadata_errors


def topic_summary(topic: str, typename: str, times_ns: npt.NDArray[np.int64]) -> TopicSummary:
    """Rates and gaps from the log times of one stream."""
    count = len(times_ns)
    if count < 2:
        return TopicSummary(topic, typename, count, 0.0, None, None, None, 0, 0.0)
    intervals = np.diff(np.sort(times_ns)).astype(np.float64) / 1e9
    positive = intervals[intervals > 0]
    median = float(np.median(positive)) if len(positive) else 0.0
    gap_mask = intervals > GAP_FACTOR * median if median > 0 else np.zeros(len(intervals), bool)
    return TopicSummary(
        topic=topic,
        typename=typename,
        messages=count,
        duration_s=float((times_ns.max() - times_ns.min()) / 1e9),
        rate_median_hz=1.0 / median if median > 0 else None,
        rate_min_hz=float(1.0 / positive.max()) if len(positive) else None,
        rate_max_hz=float(1.0 / positive.min()) if len(positive) else None,
        gaps=int(gap_mask.sum()),
        longest_gap_s=float(intervals[gap_mask].max()) if gap_mask.any() else 0.0,
    )


def summarize(path: Path | str, *, check_crc: bool = True) -> TrialSummary:
    """Summarise a trial file (finished or partial); damage and invalid metadata are reported."""
    path = Path(path)
    with TrialReader(path, skip_damaged=True) as reader:
        times: dict[int, list[int]] = {}
        crc = "not checked"
        damaged: list[str] = []
        view = reader.indexed_view()
        if view is not None:
            buf, summary = view
            try:
                arrays = {
                    c.channel_id: channel_log_times(buf, summary.chunk_indexes, c.channel_id)
                    for c in reader.channels.values()
                }
            except IndexReadError as exc:
                raise TrialFormatError(
                    f"{path}: damaged index ({exc}); `slipkit recover` may salvage the complete chunks"
                ) from exc
        else:
            for log_time, channel_id, _ in reader.iter_raw():
                times.setdefault(channel_id, []).append(log_time)
            arrays = {cid: np.asarray(t, np.int64) for cid, t in times.items()}
        if check_crc or view is None:  # a linear scan checks every chunk anyway
            bad = reader.damaged_chunks()
            origin = min((int(t.min()) for t in arrays.values() if len(t)), default=0)
            damaged = [d.describe(origin) for d in bad]
            crc = "ok" if not bad else f"failed ({len(bad)} of {reader.chunk_count} chunks)"
        topics = [
            topic_summary(info.topic, info.typename, arrays.get(info.channel_id, np.empty(0, np.int64)))
            for info in sorted(reader.channels.values(), key=lambda c: c.topic)
        ]
        topics = [_with_schema(t, reader) for t in topics]
        health = (
            "recovered" if "recovery" in reader.metadata else ("finished" if reader.finished else "partial")
        )
        metadata = {name: _decode(values) for name, values in sorted(reader.metadata.items())}
        errors, warnings = _check_metadata(reader.metadata)
        errors += [
            f"{t.topic} cannot be decoded: {t.schema}"
            for t in topics
            if t.topic in TOPIC_TYPES and t.schema not in ("current", "own")
        ]
        return TrialSummary(
            path=str(path),
            size_bytes=path.stat().st_size,
            health=health,
            crc=crc,
            torn_tail=reader.torn_tail,
            topics=topics,
            metadata=metadata,
            damaged_chunks=damaged,
            metadata_errors=errors,
            metadata_warnings=warnings,
        )


def _with_schema(topic: TopicSummary, reader: TrialReader) -> TopicSummary:
    try:
        found = reader.definition(topic.topic)
    except TrialError as exc:
        return _replace(topic, str(exc).removeprefix(f"{reader.path}: {topic.topic}: "))
    if found.current:
        return topic
    missing = missing_fields(found)
    if missing:
        return _replace(topic, f"its definition lacks today's field(s) {', '.join(missing)}")
    return _replace(topic, "own")


def _replace(topic: TopicSummary, schema: str) -> TopicSummary:
    return TopicSummary(**{**asdict(topic), "schema": schema})


#: Records nothing is computed from: invalid ones are warnings, the others errors.
INFORMATIONAL = ("software", "timing")


def _check_metadata(records: dict[str, dict[str, str]]) -> tuple[list[str], list[str]]:
    errors: list[str] = []
    warnings: list[str] = []
    for name, values in sorted(records.items()):
        cls = METADATA_TYPES.get(name)
        if cls is None:
            continue
        try:
            cls.from_record(values)
        except MetadataError as exc:
            (warnings if name in INFORMATIONAL else errors).append(f"invalid metadata: {exc}")
    return errors, warnings


def _decode(values: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, raw in values.items():
        try:
            out[key] = json.loads(raw)
        except (json.JSONDecodeError, RecursionError):
            out[key] = raw
    return out
