"""The trial file: round trips, interoperability, the writer's refusals, the two decode paths."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from schemas.errors import SchemaMismatchError, TrialError, TrialExistsError
from schemas.metadata import (
    BarometerCalibration,
    Calibration,
    RigInfo,
    SoftwareInfo,
    TimingReport,
    TrialInfo,
)
from schemas.reader import TrialReader
from schemas.topics import TOPIC_TYPES
from schemas.types import message_class
from schemas.writer import TrialWriter, WriterConfig
from tests.schemas.conftest import sample_messages

N = 40


def write_all_types(path: Path) -> dict[str, list[object]]:
    written: dict[str, list[object]] = {topic: [] for topic in TOPIC_TYPES}
    trial = TrialInfo(
        trial_id=path.stem,
        maneuver="translation",
        surface="sphere",
        surface_radius_m=0.0381,
        speed_mps=0.05,
        target_force_n=5.0,
        operator="ada",
    )
    rig = RigInfo(
        alive_map=(63, 63, 0, 0, 0, 0, 0, 0),
        unit=0,
        takktile_serial="S1",
        tcp_offset=(0, 0, 0.1, 0, 0, 0),
    )
    calibration = Calibration(
        barometers=(
            BarometerCalibration(
                row=0,
                column=0,
                a0=2009.75,
                b1=-2.37585,
                b2=-0.92047,
                c12=0.00079,
                zero_kpa=101.2,
                zero_adc=412,
            ),
        )
    )
    with TrialWriter(
        path,
        trial=trial,
        rig=rig,
        calibration=calibration,
        software=SoftwareInfo(slipkit_version="test", configuration={"rate_hz": 100}),
    ) as writer:
        for i in range(N):
            for topic, message in sample_messages(writer, i).items():
                writer.write(topic, message, i * 10_000_000)
                written[topic].append(message)
        writer.set_timing(TimingReport(duration_s=0.4, samples=N, dropped={"takktile": 0}))
    return written


@pytest.fixture(scope="module")
def trial_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[object]]]:
    path = tmp_path_factory.mktemp("trial") / "all.mcap"
    return path, write_all_types(path)


def test_finish_renames_partial_and_metadata_round_trips(
    trial_file: tuple[Path, dict[str, list[object]]],
) -> None:
    path, _ = trial_file
    assert path.exists()
    assert not path.with_name("all.mcap.partial").exists()
    with TrialReader(path) as reader:
        assert reader.finished
        assert reader.trial.surface == "sphere" and reader.trial.operator == "ada"
        assert reader.rig is not None and reader.rig.alive_map == (63, 63, 0, 0, 0, 0, 0, 0)
        assert reader.calibration is not None and reader.calibration.barometers[0].zero_adc == 412
        assert reader.software is not None and reader.software.configuration == {"rate_hz": 100}
        assert reader.timing is not None and reader.timing.samples == N
        assert reader.message_counts() == dict.fromkeys(TOPIC_TYPES, N)


@pytest.mark.parametrize("topic", sorted(TOPIC_TYPES))
def test_every_type_round_trips_and_both_decoders_agree(
    trial_file: tuple[Path, dict[str, list[object]]], topic: str
) -> None:
    path, written = trial_file
    with TrialReader(path) as reader:
        decoded = [m for _, m in reader.messages(topic)]
        fast = reader.frame(topic)
        slow = reader.frame(topic, vectorised=False)
    assert len(decoded) == N
    for original, back in zip(written[topic], decoded, strict=True):
        assert repr(back) == repr(original)
    assert fast.equals(slow), f"{topic}: vectorised and per-message frames differ"
    assert fast.height == N


def test_frame_columns_follow_the_contract(
    trial_file: tuple[Path, dict[str, list[object]]],
) -> None:
    path, written = trial_file
    with TrialReader(path) as reader:
        sync = reader.frame("/sync/sample")
        raw = reader.frame("/takktile/raw")
    assert sync.schema["header_stamp_ns"] == pl.Int64
    assert sync["header_frame_id"].to_list() == ["fingertip"] * N
    assert [f"tcp_speed_{i}" in sync.columns for i in range(6)] == [True] * 6
    first = written["/sync/sample"][3]
    np.testing.assert_array_equal(sync.row(3, named=True)["tcp_speed_5"], first.tcp_speed[5])  # type: ignore[attr-defined]
    assert raw["pressure_adc_11"].to_list() == [11 + i % 7 for i in range(N)]
    assert (sync["log_time_ns"] == sync["header_stamp_ns"]).all()


def test_readable_by_mcap_ros2_and_rosbags(
    trial_file: tuple[Path, dict[str, list[object]]],
) -> None:
    path, _ = trial_file
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        seen = {}
        for _, channel, _, decoded in reader.iter_decoded_messages():
            seen[channel.topic] = decoded
    assert set(seen) == set(TOPIC_TYPES)
    assert list(seen["/sync/sample"].tcp_force) == pytest.approx([0.5 * k + N - 1 for k in range(6)])
    with AnyReader([path]) as anyreader:
        counts: dict[str, int] = {}
        for connection, _, raw in anyreader.messages():
            message = anyreader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/robot/state":
                assert message.tcp_pose.shape == (6,)  # type: ignore[attr-defined]
    assert counts == dict.fromkeys(TOPIC_TYPES, N)


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(TrialExistsError, match="refusing to overwrite"):
        TrialWriter(path, trial=TrialInfo(trial_id="t")).open()
    assert path.read_bytes() == b"precious"
    partial = tmp_path / "u.mcap.partial"
    partial.write_bytes(b"x")
    with pytest.raises(TrialExistsError, match="slipkit recover"):
        TrialWriter(tmp_path / "u.mcap", trial=TrialInfo(trial_id="u")).open()


def test_one_type_per_topic(tmp_path: Path) -> None:
    with TrialWriter(tmp_path / "t.mcap", trial=TrialInfo(trial_id="t")) as writer:
        messages = sample_messages(writer, 0)
        with pytest.raises(SchemaMismatchError, match="must carry slipkit_msgs/msg/SyncSample"):
            writer.write("/sync/sample", messages["/robot/state"], 0)
        writer.write("/extra", messages["/robot/state"], 0)
        with pytest.raises(SchemaMismatchError, match="refusing a second type"):
            writer.write("/extra", messages["/sync/sample"], 0)


def test_flushes_on_the_interval(tmp_path: Path) -> None:
    clock = [0]
    path = tmp_path / "t.mcap"
    writer = TrialWriter(
        path,
        trial=TrialInfo(trial_id="t"),
        config=WriterConfig(flush_interval_s=0.5),
        monotonic_ns=lambda: clock[0],
    ).open()
    sizes = []
    for i in range(200):
        clock[0] = i * 10_000_000
        writer.write("/sync/sample", sample_messages(writer, i)["/sync/sample"], clock[0])
        sizes.append(writer.partial.stat().st_size)
    writer.finish()
    growth_steps = sum(1 for a, b in itertools.pairwise(sizes) if b > a)
    assert growth_steps == 3  # at 0.5, 1.0 and 1.5 s of data: nothing waits longer than the interval


def test_wall_clock_anchor_is_taken_once(tmp_path: Path) -> None:
    walls = iter([1_000, 9_999_999])  # a clock step after start must not move later stamps
    writer = TrialWriter(
        tmp_path / "t.mcap",
        trial=TrialInfo(trial_id="t"),
        monotonic_ns=lambda: 500,
        wall_ns=lambda: next(walls),
    ).open()
    assert writer.wall_ns(1500) == 2_000
    header = writer.header(1500)
    assert header.stamp.sec == 0 and header.stamp.nanosec == 2_000
    writer.finish()


def test_writer_error_in_block_still_finishes(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"

    def record_then_fail() -> None:
        with TrialWriter(path, trial=TrialInfo(trial_id="t")) as writer:
            writer.write("/sync/sample", sample_messages(writer, 0)["/sync/sample"], 0)
            raise RuntimeError("device exploded")

    with pytest.raises(RuntimeError, match="exploded"):
        record_then_fail()
    with TrialReader(path) as reader:
        assert reader.message_counts() == {"/sync/sample": 1}


def test_bad_metadata_is_rejected() -> None:
    with pytest.raises(TrialError, match="surface_axis must be x or y"):
        TrialInfo(trial_id="t", surface="cylinder", surface_radius_m=0.05)
    with pytest.raises(TrialError, match="alive_map"):
        RigInfo(alive_map=(64,) * 8)
    message_class("slipkit_msgs/msg/SyncSample")  # the registry knows our types
