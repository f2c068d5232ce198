"""One pass over a bag's mapped topics → one `Series` (numpy arrays) per stream.

Messages are stamped with their header stamp when they have a std_msgs/Header with a non-zero
stamp, otherwise with the bag's receive time. Each topic is decoded in one vectorised step when
all its messages share a byte layout (`schemas.layout`, by the bag's own definitions), else message by message
through the bag's typestore; both give the same values.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from recorder.bagimport.errors import BagReadError, UnknownTypeError
from recorder.bagimport.fields import (
    FieldMap,
    TactileFieldMap,
    bulk_rows,
    bulk_stamps,
    pose_fields,
    tactile_fields,
    velocity_fields,
    wrench_fields,
)
from recorder.bagimport.mapping import STREAMS, Stream, StreamMap
from recorder.bagimport.reader import BagFile
from recorder.bagimport.ros1bulk import BulkUnsupported, TopicMessages
from schemas.layout import FixedLayout, NotFixedLayout

log = logging.getLogger(__name__)

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
Progress = Callable[[int], None]
PROGRESS_EVERY = 2000
#: Header stamps further than this from the receive times come from another clock: not used.
MAX_HEADER_OFFSET_NS = 1_000_000_000
AnyFieldMap = FieldMap | TactileFieldMap


@dataclass
class Series:
    """One stream's messages, sorted by stamp."""

    stream: Stream
    topic: str
    receive_ns: I64
    stamp_ns: I64
    values: F64  # (n, k)
    temperature: F64 | None = None  # tactile: `temp` of a Raw, (n, k)
    from_header: int = 0  # messages stamped from their header
    dropped: int = 0  # messages skipped: array length differs from the first message's
    integer: bool = False  # tactile values were stored as integers
    vectorised: int = 0  # messages decoded by the vectorised path
    note: str = ""  # why header stamps were not used, if they were not

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


@dataclass
class _Chunk:
    receive_ns: I64
    stamp_ns: I64  # 0 where the message has no (or an unset) header stamp
    values: F64
    temperature: F64 | None


@dataclass
class _Collector:
    """A stream's decoded chunks (one per bag)."""

    stream: Stream
    topic: str
    chunks: list[_Chunk] = field(default_factory=list)
    dropped: int = 0
    integer: bool = False
    vectorised: int = 0

    def series(self) -> Series:
        chunks = [c for c in self.chunks if c.receive_ns.size]
        widths = {c.values.shape[1] for c in chunks}
        if len(widths) > 1:
            raise BagReadError(f"{self.topic}: the bags disagree on the array length ({sorted(widths)})")
        width = widths.pop() if widths else (6 if self.stream in ("velocity", "pose", "wrench") else 0)
        if not chunks:
            empty = np.zeros(0, dtype=np.int64)
            return Series(self.stream, self.topic, empty, empty.copy(), np.zeros((0, width)))
        receive = np.concatenate([c.receive_ns for c in chunks])
        header = np.concatenate([c.stamp_ns for c in chunks])
        values = np.concatenate([c.values for c in chunks])
        temps = [c.temperature for c in chunks]
        temperature = (
            np.concatenate([t for t in temps if t is not None]) if all(t is not None for t in temps) else None
        )
        stamped = header > 0
        note = ""
        if stamped.any():
            offset_ns = float(np.median(header[stamped] - receive[stamped]))
            if abs(offset_ns) > MAX_HEADER_OFFSET_NS:  # another machine's clock, or sim time
                note = (
                    f"{self.topic}: header stamps are {offset_ns / 1e9:+.1f} s from the bag's receive "
                    "times (another clock?); receive times used instead"
                )
                log.warning("%s", note)
                stamped = np.zeros_like(stamped)
        stamp = np.where(stamped, header, receive)
        order = np.argsort(stamp, kind="stable")
        return Series(
            self.stream,
            self.topic,
            receive[order],
            stamp[order],
            values[order],
            None if temperature is None else temperature[order],
            int(stamped.sum()),
            self.dropped,
            self.integer,
            self.vectorised,
            note,
        )


def field_map(bag: BagFile, stream: Stream, topic: str) -> AnyFieldMap:
    """How `topic` of `bag` is read as `stream` (raises UnknownTypeError if it cannot be)."""
    if stream in ("raw", "pressure"):
        fm = tactile_fields(bag, topic, stream)
        if stream == "raw" and fm.temperature is None:
            raise UnknownTypeError(
                f"{bag.path}: topic {topic} ({fm.msgtype}) has no temp field, so it holds no raw counts; "
                "map the raw stream to a takktile_ros Raw topic (or disable it with --map raw=)"
            )
        return fm
    maker = {"velocity": velocity_fields, "pose": pose_fields, "wrench": wrench_fields}[stream]
    return maker(bag, topic)


def check_fields(bag: BagFile, streams: StreamMap) -> None:
    """Raise UnknownTypeError now if a mapped topic of `bag` cannot be read as its stream."""
    topics = bag.topics
    for stream in STREAMS:
        topic = streams.topic(stream)
        if topic is not None and topic in topics:
            field_map(bag, stream, topic)


def read_series(
    bags: Sequence[BagFile], streams: StreamMap, progress: Progress | None = None
) -> dict[Stream, Series]:
    """Every mapped stream's messages from `bags` (one recording, possibly split over files)."""
    collectors = {s: _Collector(s, t) for s in STREAMS if (t := streams.topic(s)) is not None}
    for bag in bags:
        _read_bag(bag, collectors, progress)
    result: dict[Stream, Series] = {}
    for stream, collector in collectors.items():
        series = collector.series()
        if series.dropped:
            log.warning(
                "%s: skipped %d message(s) whose arrays differ in length from the first",
                collector.topic,
                series.dropped,
            )
        result[stream] = series
    velocity = result.get("velocity")
    if velocity is not None and len(velocity) == 0:
        raise BagReadError(f"topic {velocity.topic} holds no messages, so there is no velocity")
    return result


def _read_bag(bag: BagFile, collectors: dict[Stream, _Collector], progress: Progress | None) -> None:
    present = bag.topics
    maps = {s: field_map(bag, s, c.topic) for s, c in collectors.items() if c.topic in present}
    if not maps:
        return
    messages = _topic_messages(bag, {collectors[s].topic for s in maps}, progress)
    layouts: dict[str, npt.NDArray[np.void] | None] = {}
    for stream, fm in maps.items():
        c = collectors[stream]
        topic = c.topic
        if topic not in layouts:
            layouts[topic] = _vectorised(bag, present[topic].msgtype, messages[topic].rows)
        receive = messages[topic].times_ns
        records = layouts[topic]
        chunk = _bulk_chunk(records, fm, receive) if records is not None else None
        if chunk is not None:
            c.vectorised += int(receive.size)
        else:
            chunk = _message_chunk(bag, fm, c, messages[topic].blobs(), receive)
        if isinstance(fm, TactileFieldMap):
            c.integer = fm.integer
        c.chunks.append(chunk)


def _topic_messages(bag: BagFile, topics: set[str], progress: Progress | None) -> dict[str, TopicMessages]:
    """Every message of `topics`: a chunk at a time from a ROS 1 bag that allows it, otherwise
    one message at a time."""
    try:
        bulk = bag.bulk_messages(topics)
    except BulkUnsupported as exc:
        log.debug("%s: reading message by message (%s)", bag.path, exc)
    else:
        if progress is not None:
            progress(sum(len(m) for m in bulk.values()))
        return bulk
    blobs: dict[str, list[bytes]] = {topic: [] for topic in topics}
    times: dict[str, list[int]] = {topic: [] for topic in topics}
    count = 0
    for topic, t, raw in bag.messages(blobs):
        blobs[topic].append(raw)
        times[topic].append(t)
        count += 1
        if progress is not None and count % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    if progress is not None:
        progress(count % PROGRESS_EVERY)
    return {topic: TopicMessages(np.asarray(times[topic], dtype=np.int64), blobs[topic]) for topic in topics}


def _vectorised(
    bag: BagFile, msgtype: str, blobs: npt.NDArray[np.uint8] | list[bytes]
) -> npt.NDArray[np.void] | None:
    if len(blobs) == 0:
        return None
    try:
        first = blobs[0].tobytes() if isinstance(blobs, np.ndarray) else blobs[0]
        layout = FixedLayout.of(msgtype, first, bag.typestore, ros1=bag.kind == "ros1")
        return layout.records(blobs)
    except NotFixedLayout as exc:
        log.debug("%s %s: decoding message by message (%s)", bag.path, msgtype, exc)
        return None


def _bulk_chunk(records: npt.NDArray[np.void], fm: AnyFieldMap, receive: I64) -> _Chunk | None:
    """The chunk from vectorised records; None when the layout lacks a field (decode one by one)."""
    names = records.dtype.names or ()
    header = bulk_stamps(records, fm) if fm.stamp is not None else None
    stamps = header if header is not None else np.zeros(receive.size, dtype=np.int64)
    if isinstance(fm, TactileFieldMap):
        if "pressure" not in names or (fm.temperature_field and fm.temperature_field not in names):
            return None  # empty arrays: let the per-message path count them as dropped
        values = np.asarray(records["pressure"], dtype=np.float64).reshape(receive.size, -1)
        temps = (
            np.asarray(records[fm.temperature_field], dtype=np.float64).reshape(receive.size, -1)
            if fm.temperature_field
            else None
        )
        if temps is not None and temps.shape != values.shape:
            return None
        return _Chunk(receive, stamps, values, temps)
    if any(c not in names for c in fm.columns):
        return None
    return _Chunk(receive, stamps, bulk_rows(records, fm), None)


def _message_chunk(bag: BagFile, fm: AnyFieldMap, c: _Collector, blobs: list[bytes], receive: I64) -> _Chunk:
    decode = bag.decoder(fm.topic)
    stamp = fm.stamp
    keep: list[int] = []
    stamps: list[int] = []
    rows: list[Any] = []
    temps: list[Any] = []
    width: int | None = None
    for i, raw in enumerate(blobs):
        try:
            msg = decode(raw)
        except Exception as exc:  # rosbags raises SerdeError or struct errors on damaged payloads
            raise BagReadError(f"{bag.path}: message {i} on {fm.topic} does not decode ({exc})") from exc
        if isinstance(fm, TactileFieldMap):
            p = fm.pressure(msg)
            temp = fm.temperature(msg) if fm.temperature is not None else None
            width = len(p) if width is None else width
            if len(p) != width or len(p) == 0 or (temp is not None and len(temp) != len(p)):
                c.dropped += 1
                continue
            rows.append(p)
            if temp is not None:
                temps.append(temp)
        else:
            rows.append(fm.row(msg))
        keep.append(i)
        stamps.append(stamp(msg) if stamp is not None else 0)
    n = len(keep)
    values = np.asarray(rows, dtype=np.float64).reshape(n, -1) if n else np.zeros((0, width or 6))
    temperature = np.asarray(temps, dtype=np.float64).reshape(n, -1) if temps else None
    if isinstance(fm, TactileFieldMap) and fm.temperature is not None and temperature is None:
        temperature = np.zeros_like(values)
    return _Chunk(receive[keep], np.asarray(stamps, dtype=np.int64), values, temperature)
