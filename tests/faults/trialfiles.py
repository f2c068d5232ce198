"""Trial files that are not what they claim, built byte by byte for the issue-13 fault tests.

Not through `sim.synthetic` (the builder of valid trials) on purpose: these files hold what the
TrialWriter refuses to write, another layout of SyncSample or wrong-typed metadata.

* `write_layout_trial`: a finished trial whose /sync/sample schema record embeds a given
  definition of SyncSample (an "old version" with fields in another order, or lacking one) and
  whose messages are serialised in that layout, with metadata values that may be overridden
  (wrong-typed values);
* `damage_chunk`: a copy of a trial with one chunk's bytes changed and its CRC left as it was;
* `padded`: a file followed by megabytes of zeros (sparse, so cheap to make).
"""

from __future__ import annotations

import struct
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from schemas import topics
from schemas.mcapwrite import McapWriter
from schemas.metadata import Calibration, RigInfo, SoftwareInfo, TrialInfo
from schemas.types import schema_text

SYNC_TYPE = "slipkit_msgs/msg/SyncSample"
SAMPLES = 300  # 3 s at 100 Hz, static then sliding: windows of both classes
T0_NS = 1_700_000_000_000_000_000
COUNTS = -300.0  # zeroed counts under load; kPa are 0.126 kPa per count: far apart
KPA_PER_COUNT = 0.126
FORCE_N = 5.0
ZEROED_KPA_LINE = "float64[6] pressure_zeroed_kpa\n"


def swapped_definition() -> str:
    """Today's SyncSample definition with pressure_zeroed_kpa and pressure_zeroed_counts swapped."""
    text = schema_text(SYNC_TYPE)
    lines = text.splitlines(keepends=True)
    kpa = next(i for i, line in enumerate(lines) if line.startswith("float64[6] pressure_zeroed_kpa"))
    counts = next(i for i, line in enumerate(lines) if line.startswith("float64[6] pressure_zeroed_counts"))
    lines[kpa], lines[counts] = lines[counts], lines[kpa]
    swapped = "".join(lines)
    assert swapped != text and len(swapped) == len(text)
    return swapped


def without_field(field: str) -> str:
    """Today's SyncSample definition without one field (an older version that lacked it)."""
    lines = schema_text(SYNC_TYPE).splitlines(keepends=True)
    kept = [line for line in lines if not line.startswith(f"float64[6] {field}")]
    assert len(kept) == len(lines) - 1
    return "".join(kept)


def _store(definition: str) -> Typestore:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(definition, SYNC_TYPE))
    return store


def sample_values(i: int) -> dict[str, Any]:
    """The fields of sample `i`: pressed at FORCE_N, static for the first half, then sliding along x."""
    sliding = i >= SAMPLES // 2
    counts = np.full(6, COUNTS) + (np.sin(i * 0.7) * 40.0 if sliding else 0.0)
    speed = np.zeros(6)
    speed[0] = 0.05 if sliding else 0.0
    x = 0.4 + 0.05 * max(0, i - SAMPLES // 2) * 0.01
    return {
        "seq": i,
        "takktile_seq": i,
        "robot_seq": i,
        "stamp_ns": i * 10_000_000,
        "sync_mode": 0,
        "robot_valid": True,
        "robot_age_ns": 2_000_000,
        "robot_skew_ns": 0,
        "pressure_kpa": 101.3 - counts * KPA_PER_COUNT,
        "pressure_zeroed_kpa": -counts * KPA_PER_COUNT,
        "pressure_zeroed_counts": counts,
        "temperature_c": np.full(6, 25.0),
        "tcp_pose": np.array([x, -0.3, 0.199, np.pi, 0.0, 0.0]),
        "tcp_speed": speed,
        "tcp_force": np.array([0.0, 0.0, FORCE_N, 0.0, 0.0, 0.0]),
    }


def _message(store: Typestore, i: int) -> bytes:
    stamp = T0_NS + i * 10_000_000
    time_cls = store.types["builtin_interfaces/msg/Time"]
    header = store.types["std_msgs/msg/Header"](
        stamp=time_cls(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id="fingertip"
    )
    names = [name for name, _ in store.fielddefs[SYNC_TYPE][1] if name != "header"]
    values = sample_values(i)
    message = store.types[SYNC_TYPE](header=header, **{name: values[name] for name in names})
    return bytes(store.serialize_cdr(message, SYNC_TYPE))


def metadata_records(trial_id: str) -> dict[str, dict[str, str]]:
    """The metadata a recorded trial carries, as MCAP metadata maps."""
    records = (
        TrialInfo(trial_id=trial_id, maneuver="translation", source="simulated", speed_mps=0.05),
        RigInfo(alive_map=(63, 0, 0, 0, 0, 0, 0, 0), takktile_url="synthetic", robot_url="synthetic"),
        Calibration(),
        SoftwareInfo(slipkit_version="0.0.1-old"),
    )
    return {r.record_name: r.to_record() for r in records}


def write_layout_trial(
    path: Path,
    definition: str | None = None,
    *,
    overrides: dict[tuple[str, str], str] | None = None,
) -> Path:
    """A finished trial with only /sync/sample, written in `definition` (default: today's), with
    `overrides` {(record, key): raw JSON text} applied to its metadata."""
    definition = definition if definition is not None else schema_text(SYNC_TYPE)
    store = _store(definition)
    records = metadata_records(path.name.removesuffix(".mcap"))
    for (record, key), raw in (overrides or {}).items():
        records[record][key] = raw
    with path.open("xb") as f:
        writer = McapWriter(f, chunk_size=64 * 1024, compression="zstd")
        writer.start(profile="ros2", library="slipkit 0.0.1-old")
        for name, values in records.items():
            writer.add_metadata(name, values)
        schema = writer.register_schema(SYNC_TYPE, "ros2msg", definition.encode())
        channel = writer.register_channel(topics.SYNC_SAMPLE, "cdr", schema)
        for i in range(SAMPLES):
            writer.add_messages(
                channel, first_sequence=i, log_times=[T0_NS + i * 10_000_000], payloads=[_message(store, i)]
            )
        writer.finish()
    return path


# -- damage -------------------------------------------------------------------------------------


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) byte offsets of every chunk record of an indexed file."""
    summary = SeekingReader(BytesIO(data)).get_summary()
    assert summary is not None
    return sorted(
        (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in summary.chunk_indexes
    )


def messages_in_chunk(data: bytes, offset: int, topic: str) -> int:
    """Messages of `topic` in the chunk record at `offset` of an intact file."""
    summary = SeekingReader(BytesIO(data)).get_summary()
    assert summary is not None
    (channel,) = [c.id for c in summary.channels.values() if c.topic == topic]
    stream = BytesIO(data)
    stream.seek(offset)
    chunk = next(iter(StreamReader(stream, skip_magic=True, emit_chunks=True).records))
    assert isinstance(chunk, Chunk)
    return sum(1 for r in breakup_chunk(chunk) if isinstance(r, Message) and r.channel_id == channel)


FORCE_BYTES = struct.pack("<6d", 0.0, 0.0, FORCE_N, 0.0, 0.0, 0.0)
FORCE_50_BYTES = struct.pack("<6d", 0.0, 0.0, 50.0, 0.0, 0.0, 0.0)


def with_forces_50n(data: bytes, chunk: int) -> tuple[bytes, int, int]:
    """`data` (an uncompressed trial) with the 5 N forces in chunk number `chunk` set to 50 N and its
    CRC left as it was; (new bytes, chunk offset, forces changed)."""
    start, end = chunk_spans(data)[chunk]
    body = data[start:end]
    changed = body.count(FORCE_BYTES)
    assert changed, "no 5 N force in that chunk"
    return data[:start] + body.replace(FORCE_BYTES, FORCE_50_BYTES) + data[end:], start, changed


def padded(source: bytes, path: Path, zeros: int) -> Path:
    """`source` followed by `zeros` zero bytes (a sparse file: nothing is written for them)."""
    with path.open("xb") as f:
        f.write(source)
        f.truncate(len(source) + zeros)
    return path
