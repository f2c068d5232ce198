"""The reader's trust in a file: its own definitions, chunk CRCs, padding, typed metadata."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import SeekingReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from schemas.embedded import definition
from schemas.errors import MetadataError, SchemaMismatchError, TrialFormatError
from schemas.mcapwrite import McapWriter
from schemas.metadata import Calibration, RigInfo, TimingReport, TrialInfo
from schemas.reader import TrialReader
from schemas.scan import MAGIC, UNKNOWN_RUN_LIMIT, record_extent
from schemas.summary import summarize
from schemas.types import schema_text
from schemas.writer import TrialWriter, WriterConfig
from tests.schemas.conftest import sample_messages

PRESSURE = "slipkit_msgs/msg/TakkTilePressure"
T0 = 1_700_000_000_000_000_000


def _old_pressure_definition() -> str:
    """TakkTilePressure as an older writer might have had it: float32 kPa, fields reordered."""
    today = schema_text(PRESSURE)
    body, sep, deps = today.partition("=" * 80 + "\n")
    lines = [line for line in body.splitlines() if line and not line.startswith("#")]
    header, seq, kpa, zeroed, temperature = lines
    reordered = [header, temperature, zeroed.replace("float64[]", "float32[]"), seq, kpa, "float64 extra"]
    return "\n".join(reordered) + "\n" + sep + deps


def _write_pressure_trial(path: Path, text: str, n: int = 20) -> Path:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, PRESSURE))
    time_cls, header_cls = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    with path.open("xb") as f:
        writer = McapWriter(f, chunk_size=4096, compression="zstd")
        writer.start(profile="ros2", library="test")
        writer.add_metadata("trial", TrialInfo(trial_id="p").to_record())
        channel = writer.register_channel(
            "/takktile/pressure", "cdr", writer.register_schema(PRESSURE, "ros2msg", text.encode())
        )
        for i in range(n):
            stamp = T0 + i * 10_000_000
            header = header_cls(stamp=time_cls(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="f")
            values = {
                "seq": i,
                "pressure_kpa": np.full(4, 100.0 + i),
                "pressure_zeroed_kpa": np.full(4, 0.5 * i, dtype=np.float32),
                "temperature_c": np.full(4, 25.0),
                "temperature_k": np.full(4, 298.15),
                "extra": 1.0,
            }
            fields = [name for name, _ in store.fielddefs[PRESSURE][1] if name != "header"]
            message = store.types[PRESSURE](header=header, **{k: values[k] for k in fields})
            writer.add_messages(
                channel,
                first_sequence=i,
                log_times=[stamp],
                payloads=[store.serialize_cdr(message, PRESSURE)],
            )
        writer.finish()
    return path


def test_a_reordered_retyped_definition_maps_onto_todays_columns(tmp_path: Path) -> None:
    path = _write_pressure_trial(tmp_path / "p.mcap", _old_pressure_definition())
    with TrialReader(path) as reader:
        found = reader.definition("/takktile/pressure")
        frame = reader.frame("/takktile/pressure")
        generic = reader.frame("/takktile/pressure", vectorised=False)
    assert not found.current and found.known
    assert frame.equals(generic)
    assert "extra" not in frame.columns and frame.columns[:3] == [
        "log_time_ns",
        "header_stamp_ns",
        "header_frame_id",
    ]
    assert frame.get_column("seq").to_list() == list(range(20))
    assert frame.get_column("pressure_kpa_0").to_list() == [100.0 + i for i in range(20)]
    assert frame.get_column("pressure_zeroed_kpa_3").dtype == frame.get_column("pressure_kpa_3").dtype
    assert frame.get_column("pressure_zeroed_kpa_3").to_list()[:3] == [0.0, 0.5, 1.0]


def test_todays_text_and_a_comment_only_change_use_todays_store(tmp_path: Path) -> None:
    today = schema_text(PRESSURE)
    assert definition(PRESSURE, "ros2msg", today.encode()).current
    commented = "# an older comment\n" + today.replace("# per barometer", "# per sensor")
    assert definition(PRESSURE, "ros2msg", commented.encode()).current
    with pytest.raises(TrialFormatError, match="no message definition"):
        definition(PRESSURE, "ros2msg", b"")
    with pytest.raises(TrialFormatError, match="not ros2msg"):
        definition(PRESSURE, "jsonschema", today.encode())
    with pytest.raises(TrialFormatError, match="unreadable embedded message definition"):
        definition(PRESSURE, "ros2msg", b"float64[ oops\n")


def test_a_definition_lacking_a_field_is_refused_before_decoding(tmp_path: Path) -> None:
    text = _old_pressure_definition().replace("float64[] temperature_c", "float64[] temperature_k")
    path = _write_pressure_trial(tmp_path / "p.mcap", text)
    with (
        TrialReader(path) as reader,
        pytest.raises(SchemaMismatchError, match=r"lacks today's field\(s\) temperature_c"),
    ):
        reader.frame("/takktile/pressure")


# -- chunk CRCs --------------------------------------------------------------------------------


def _trial(path: Path, n: int = 120) -> Path:
    clock = [0]
    with TrialWriter(
        path,
        trial=TrialInfo(trial_id=path.stem.split(".")[0]),
        config=WriterConfig(compression="none", chunk_size=4096),
        monotonic_ns=lambda: clock[0],
    ) as writer:
        for i in range(n):
            clock[0] = i * 10_000_000
            for topic, message in sample_messages(writer, i).items():
                writer.write(topic, message, clock[0])
    return path


def _flip_in_second_chunk(data: bytes) -> tuple[bytes, int]:
    """One byte of the (uncompressed) records of the second chunk flipped, its CRC unchanged;
    (bytes, chunk offset)."""
    summary = SeekingReader(io.BytesIO(data)).get_summary()
    assert summary is not None
    offset = sorted(c.chunk_start_offset for c in summary.chunk_indexes)[1]
    damaged = bytearray(data)
    damaged[offset + 200] ^= 0xFF  # past the chunk's own fields: inside its records
    return bytes(damaged), offset


def test_a_crc_failure_is_refused_by_default_and_left_out_on_request(tmp_path: Path) -> None:
    data = _trial(tmp_path / "t.mcap").read_bytes()
    damaged, offset = _flip_in_second_chunk(data)
    path = tmp_path / "damaged.mcap"
    path.write_bytes(damaged)
    with (
        TrialReader(path) as reader,
        pytest.raises(TrialFormatError, match=f"chunk at byte {offset} fails its CRC"),
    ):
        reader.frame("/robot/state")
    with TrialReader(path, skip_damaged=True) as reader:
        frame = reader.frame("/robot/state")
        assert reader.skipped_chunks == {offset}
        (chunk,) = reader.damaged_chunks()
    assert chunk.offset == offset and 0 < frame.height < 120
    assert frame.height + dict(chunk.messages)["/robot/state"] == 120
    summary = summarize(path)
    assert summary.crc == f"failed (1 of {summary_chunks(path)} chunks)" and len(summary.problems) == 1


def summary_chunks(path: Path) -> int:
    with TrialReader(path) as reader:
        return reader.chunk_count


def test_a_partial_file_with_a_damaged_chunk_is_scanned_past_it(tmp_path: Path) -> None:
    data = _trial(tmp_path / "t.mcap").read_bytes()
    damaged, offset = _flip_in_second_chunk(data)
    partial = tmp_path / "p.mcap.partial"
    partial.write_bytes(damaged[: len(damaged) * 3 // 4])
    summary = summarize(partial)
    assert summary.health == "partial" and summary.crc.startswith("failed (1 of ")
    assert summary.damaged_chunks[0].startswith(f"the chunk at byte {offset} (")
    assert "fails its CRC" in summary.damaged_chunks[0]
    with TrialReader(partial) as reader, pytest.raises(TrialFormatError, match="fails its CRC"):
        list(reader.iter_raw())


# -- padding ------------------------------------------------------------------------------------


def test_the_record_walk_stops_at_zeros_and_at_runs_of_unknown_records(tmp_path: Path) -> None:
    path = tmp_path / "junk.mcap"
    unknown = bytes([0x42]) + (0).to_bytes(8, "little")  # an unknown opcode, empty body
    path.write_bytes(MAGIC + unknown * (UNKNOWN_RUN_LIMIT // len(unknown) + 10))
    with path.open("rb") as f:
        extent = record_extent(f, path.stat().st_size, 1 << 20)
    assert extent.end == len(MAGIC) and "no valid MCAP record" in extent.reason
    path.write_bytes(MAGIC + unknown * 3 + bytes(1000))
    with path.open("rb") as f:
        extent = record_extent(f, path.stat().st_size, 1 << 20)
    assert extent.end == len(MAGIC) + 3 * len(unknown) and "zero bytes" in extent.reason


# -- typed metadata -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "key", "raw", "match"),
    [
        (Calibration, "barometers", "5", "calibration.barometers must be a list of objects with row"),
        (Calibration, "barometers", '[{"row": 0}]', r"calibration.barometers\[0\] lacks column"),
        (Calibration, "unwrap", '"yes"', "calibration.unwrap must be true or false"),
        (
            RigInfo,
            "alive_map",
            "[1.5, 0, 0, 0, 0, 0, 0, 0]",
            r"rig.alive_map\[0\] must be an integer, got 1.5",
        ),
        (RigInfo, "frame_rate_hz", "NaN", "rig.frame_rate_hz must be a finite number"),
        (TrialInfo, "trial_id", '{"a": 1}', 'trial.trial_id must be a string, got {"a": 1}'),
        (TrialInfo, "repeat", "true", "trial.repeat must be an integer, got true"),
        (TrialInfo, "speed_mps", '"fast"', 'trial.speed_mps must be a number or null, got "fast"'),
        (TimingReport, "dropped", '{"raw": "x"}', 'timing.dropped.raw must be an integer, got "x"'),
    ],
)
def test_a_wrong_typed_metadata_value_is_named(cls: type, key: str, raw: str, match: str) -> None:
    base = (cls(trial_id="t") if cls is TrialInfo else cls()).to_record()
    with pytest.raises(MetadataError, match=match):
        cls.from_record({**base, key: raw})  # type: ignore[attr-defined]


def test_valid_records_round_trip_and_ints_pass_as_floats() -> None:
    rig = RigInfo(alive_map=(63, 1, 0, 0, 0, 0, 0, 0), frame_rate_hz=50.0)
    assert RigInfo.from_record(rig.to_record()) == rig
    record = {**TrialInfo(trial_id="t").to_record(), "speed_mps": "1", "future_field": json.dumps([1])}
    assert TrialInfo.from_record(record).speed_mps == 1
