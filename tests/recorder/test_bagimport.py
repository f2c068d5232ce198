"""Importing legacy bags: every takktile_ros variant, ROS 1 and ROS 2 containers, values and timing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from rosbags.typesys import Stores, get_typestore

from recorder.bagimport import BagFile, ImportOptions, import_bags, resolve_streams
from recorder.bagimport import series as series_module
from recorder.bagimport.ros1bulk import BulkUnsupported
from recorder.bagimport.rotations import rotvec_to_matrix
from recorder.bagimport.series import read_series
from schemas import topics
from schemas.layout import FixedLayout, NotFixedLayout
from schemas.trial import TrialReader
from sim.bagbuilder import (
    ROBOT_LATENCY_NS,
    BagSpec,
    Recording,
    Variant,
    pose_at,
    recording,
    twist_at,
    write_ros1_bag,
    write_ros2_bag,
)

CONTAINERS = ("ros1", "ros2-mcap", "ros2-sqlite3")
VARIANTS: tuple[Variant, ...] = ("int32", "float32", "header")


def build(tmp_path: Path, container: str, rec: Recording, spec: BagSpec, name: str = "legacy") -> Path:
    if container == "ros1":
        return write_ros1_bag(tmp_path / f"{name}.bag", rec, spec)
    return write_ros2_bag(
        tmp_path / name, rec, spec, storage="mcap" if container == "ros2-mcap" else "sqlite3"
    )


def import_one(tmp_path: Path, bag: Path, **options: Any) -> Path:
    out = tmp_path / "trials"
    out.mkdir(exist_ok=True)
    trials = import_bags([bag], ImportOptions(out_dir=out, **options))
    assert len(trials) == 1
    return trials[0].path


def frames(path: Path) -> dict[str, pl.DataFrame]:
    with TrialReader(path) as reader:
        return {t: reader.frame(t) for t in reader.channels}


def cols(df: pl.DataFrame, name: str) -> np.ndarray[Any, Any]:
    return df.select([f"{name}_{i}" for i in range(6)]).to_numpy()


@pytest.mark.parametrize("container", CONTAINERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_import_matches_the_bag_values_and_times(tmp_path: Path, container: str, variant: Variant) -> None:
    rec = recording(1.5)
    bag = build(tmp_path, container, rec, BagSpec(variant=variant, wrench_topic="/wrench"))
    path = import_one(tmp_path, bag)

    with TrialReader(path) as reader:
        trial, rig, timing = reader.trial, reader.rig, reader.timing
        counts = reader.message_counts()
    assert trial.source == "imported"
    assert trial.imported_from == str(bag)
    assert trial.maneuver == "imported"
    assert rig is not None and rig.alive_map[0] == 0b111111 and rig.frame_rate_hz == 100.0
    assert timing is not None and timing.samples == rec.tactile_ns.size
    # the replay ends where the data ends (not at its next 1 s tick), and is never "late"
    first, last = (
        min(rec.tactile_ns[0], rec.robot_receive_ns[0]),
        max(rec.tactile_ns[-1], rec.robot_receive_ns[-1]),
    )
    span_s = (last - first) / 1e9
    assert span_s <= timing.duration_s <= span_s + 0.011 and timing.late_ticks == 0
    assert set(counts) >= {
        topics.TAKKTILE_RAW,
        topics.TAKKTILE_PRESSURE,
        topics.ROBOT_STATE,
        topics.SYNC_SAMPLE,
        topics.DIAGNOSTICS,
    }

    f = frames(path)
    sync = f[topics.SYNC_SAMPLE]
    t = rec.tactile_ns
    # one sync sample per tactile message, at its time (log time = the bag's time)
    assert sync["stamp_ns"].to_numpy().tolist() == t.tolist()
    assert sync["log_time_ns"].to_numpy().tolist() == t.tolist()
    assert sync["header_stamp_ns"].to_numpy().tolist() == t.tolist()
    np.testing.assert_array_equal(cols(sync, "pressure_zeroed_counts"), rec.zeroed)
    assert np.isnan(cols(sync, "pressure_kpa")).all() and np.isnan(cols(sync, "pressure_zeroed_kpa")).all()
    np.testing.assert_allclose(cols(sync, "temperature_c"), (rec.tadc - 498) / -5.35 + 25)
    # velocity, pose and wrench interpolated at the frame times (all linear in time)
    assert sync["robot_valid"].all()
    np.testing.assert_allclose(cols(sync, "tcp_speed"), twist_at(t), atol=1e-12)
    np.testing.assert_allclose(cols(sync, "tcp_pose"), pose_at(t), atol=1e-9)
    wrench_z = np.interp(t, rec.robot_stamp_ns, rec.wrench[:, 2])
    np.testing.assert_allclose(cols(sync, "tcp_force")[:, 2], wrench_z, atol=1e-12)
    assert (sync["robot_skew_ns"] == 0).all()

    raw = f[topics.TAKKTILE_RAW]
    np.testing.assert_array_equal(raw.select([f"pressure_adc_{i}" for i in range(6)]).to_numpy(), rec.padc)
    np.testing.assert_array_equal(raw.select([f"temperature_adc_{i}" for i in range(6)]).to_numpy(), rec.tadc)

    robot = f[topics.ROBOT_STATE]
    assert robot["sample_ns"].to_numpy().tolist() == rec.robot_stamp_ns.tolist()
    assert robot["receive_ns"].to_numpy().tolist() == rec.robot_receive_ns.tolist()
    assert robot["log_time_ns"].to_numpy().tolist() == rec.robot_receive_ns.tolist()
    np.testing.assert_allclose(cols(robot, "tcp_speed"), rec.twist)


def test_twist_without_header_is_stamped_with_the_receive_time(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros1_bag(tmp_path / "twist.bag", rec, BagSpec(velocity_type="Twist", pose_topic=None))
    sync = frames(import_one(tmp_path, bag))[topics.SYNC_SAMPLE]
    t = rec.tactile_ns
    np.testing.assert_allclose(cols(sync, "tcp_speed"), twist_at(t - ROBOT_LATENCY_NS), atol=1e-12)
    # no pose: identity orientation at the origin, and the trial says so
    assert (cols(sync, "tcp_pose") == 0).all()
    with TrialReader(tmp_path / "trials" / "twist.mcap") as reader:
        assert "no pose topic" in reader.trial.notes
        assert np.isnan(cols(reader.frame(topics.SYNC_SAMPLE), "tcp_force")).all()


def test_touch_only_bag_fills_zeroed_counts_and_leaves_kpa_nan(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros1_bag(tmp_path / "touch.bag", rec, BagSpec(raw_topic=None))
    path = import_one(tmp_path, bag)
    f = frames(path)
    assert f.get(topics.TAKKTILE_RAW, pl.DataFrame()).height == 0  # no raw counts in the bag
    pressure = f[topics.TAKKTILE_PRESSURE]  # but the recorded topic set otherwise
    assert pressure.height == rec.tactile_ns.size
    assert np.isnan(cols(pressure, "pressure_kpa")).all() and np.isnan(cols(pressure, "temperature_c")).all()
    sync = f[topics.SYNC_SAMPLE]
    np.testing.assert_array_equal(cols(sync, "pressure_zeroed_counts"), rec.zeroed)
    assert np.isnan(cols(sync, "pressure_kpa")).all()
    assert np.isnan(cols(sync, "temperature_c")).all()


def test_raw_only_bag_is_zeroed_against_its_first_frame(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros2_bag(tmp_path / "raw", rec, BagSpec(variant="float32", touch_topic=None))
    sync = frames(import_one(tmp_path, bag))[topics.SYNC_SAMPLE]
    np.testing.assert_array_equal(cols(sync, "pressure_zeroed_counts"), rec.padc - rec.padc[0])


def test_map_overrides_the_velocity_topic_and_the_pressure_source(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros1_bag(tmp_path / "custom.bag", rec, BagSpec(velocity_topic="/slip_velocity"))
    # /slip_velocity is no default name, but it is the only TwistStamped topic
    trials = import_bags([bag], ImportOptions(out_dir=tmp_path))
    assert trials[0].streams.velocity == "/slip_velocity"
    out = tmp_path / "mapped"
    out.mkdir()
    trials = import_bags(
        [bag],
        ImportOptions(out_dir=out, overrides={"velocity": "/slip_velocity", "pressure": "/takktile/raw"}),
    )
    assert trials[0].streams.pressure == "/takktile/raw"
    sync = frames(trials[0].path)[topics.SYNC_SAMPLE]
    np.testing.assert_array_equal(cols(sync, "pressure_zeroed_counts"), rec.padc - rec.padc[0])
    np.testing.assert_allclose(cols(sync, "tcp_speed"), twist_at(rec.tactile_ns), atol=1e-12)


def test_sensor_frame_velocity_is_rotated_into_the_base_frame(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros1_bag(tmp_path / "sensor.bag", rec)
    sync = frames(import_one(tmp_path, bag, velocity_frame="sensor"))[topics.SYNC_SAMPLE]
    t = rec.tactile_ns
    # the robot sample is rotated at its own time, then interpolated at the frame time
    rotated = np.einsum("nij,nj->ni", rotvec_to_matrix(rec.pose[:, 3:]), rec.twist[:, :3])
    expected = np.column_stack([np.interp(t, rec.robot_stamp_ns, rotated[:, j]) for j in range(3)])
    np.testing.assert_allclose(cols(sync, "tcp_speed")[:, :3], expected, atol=1e-8)
    assert not np.allclose(expected, twist_at(t)[:, :3])


def test_trial_per_segment_splits_at_tactile_gaps(tmp_path: Path) -> None:
    rec = recording(4.0, gaps_s=((1.0, 2.5),))
    bag = write_ros1_bag(tmp_path / "gappy.bag", rec)
    trials = import_bags([bag], ImportOptions(out_dir=tmp_path, trial_per="segment"))
    assert [t.path.name for t in trials] == ["gappy-seg01.mcap", "gappy-seg02.mcap"]
    first, second = (
        rec.tactile_ns[rec.tactile_ns < 2e9 + rec.tactile_ns[0]],
        rec.tactile_ns[rec.tactile_ns > 2.4e9 + rec.tactile_ns[0]],
    )
    assert [t.samples for t in trials] == [first.size, second.size]
    second_sync = frames(trials[1].path)[topics.SYNC_SAMPLE]
    assert second_sync["stamp_ns"].to_numpy().tolist() == second.tolist()
    with TrialReader(trials[1].path) as reader:
        assert "segment 2 of 2" in reader.trial.notes
        robot = reader.frame(topics.ROBOT_STATE)["sample_ns"].to_numpy()
    assert robot.min() >= second[0] - 500_000_000 and robot.max() <= second[-1] + 500_000_000
    whole = tmp_path / "whole"
    whole.mkdir()
    (single,) = import_bags([bag], ImportOptions(out_dir=whole))
    assert single.samples == rec.tactile_ns.size


def test_join_merges_tactile_and_robot_recorded_in_separate_bags(tmp_path: Path) -> None:
    rec = recording(1.0)
    tactile = write_ros1_bag(tmp_path / "tactile.bag", rec, BagSpec(velocity_topic=None, pose_topic=None))
    robot = write_ros1_bag(tmp_path / "robot.bag", rec, BagSpec(raw_topic=None, touch_topic=None))
    (trial,) = import_bags([tactile, robot], ImportOptions(out_dir=tmp_path, join=True))
    assert trial.path.name == "tactile.mcap"
    with TrialReader(trial.path) as reader:
        assert reader.trial.imported_from == f"{tactile}, {robot}"
        sync = reader.frame(topics.SYNC_SAMPLE)
    np.testing.assert_allclose(cols(sync, "tcp_speed"), twist_at(rec.tactile_ns), atol=1e-12)


def test_last_mode_takes_the_latest_received_robot_sample(tmp_path: Path) -> None:
    rec = recording(1.0)
    bag = write_ros1_bag(tmp_path / "last.bag", rec)
    sync = frames(import_one(tmp_path, bag, sync_mode="last"))[topics.SYNC_SAMPLE]
    t = rec.tactile_ns
    received = rec.robot_receive_ns
    index = np.searchsorted(received, t, side="right") - 1
    valid = index >= 0
    np.testing.assert_allclose(cols(sync, "tcp_speed")[valid], rec.twist[index[valid]])
    assert (sync["sync_mode"] == 1).all()


def test_parallel_jobs_import_every_bag(tmp_path: Path) -> None:
    rec = recording(0.5)
    bags = [write_ros1_bag(tmp_path / f"b{i}.bag", rec) for i in range(3)]
    trials = import_bags(bags, ImportOptions(out_dir=tmp_path), jobs=2)
    assert [t.path.name for t in trials] == ["b0.mcap", "b1.mcap", "b2.mcap"]
    assert all(t.samples == rec.tactile_ns.size for t in trials)


@pytest.mark.parametrize("container", ["ros1", "ros2-mcap"])
def test_vectorised_and_per_message_decoding_agree(
    tmp_path: Path, container: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    rec = recording(0.5)
    bag = build(tmp_path, container, rec, BagSpec(variant="header", wrench_topic="/wrench"))
    with BagFile(bag) as opened:
        streams = resolve_streams({n: i.msgtype for n, i in opened.topics.items()})
        fast = read_series([opened], streams)
        monkeypatch.setattr(series_module, "_vectorised", lambda *_: None)
        slow = read_series([opened], streams)
    assert set(fast) == set(slow) == {"raw", "pressure", "velocity", "pose", "wrench"}
    for stream, s in fast.items():
        assert s.vectorised == len(s) > 0 and slow[stream].vectorised == 0
        np.testing.assert_array_equal(s.stamp_ns, slow[stream].stamp_ns)
        np.testing.assert_array_equal(s.receive_ns, slow[stream].receive_ns)
        np.testing.assert_allclose(s.values, slow[stream].values, rtol=0, atol=1e-15)
        assert s.from_header == slow[stream].from_header == len(s)


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_ros1_bag_read_by_chunks_gives_rosbags_messages(tmp_path: Path, variant: Variant) -> None:
    """The chunk-at-a-time reader yields exactly the payloads and times rosbags' own reader does,
    topic by topic in its order."""
    rec = recording(0.7)
    bag = build(tmp_path, "ros1", rec, BagSpec(variant=variant, wrench_topic="/wrench"))
    with BagFile(bag) as opened:
        wanted = set(opened.topics)
        bulk = opened.bulk_messages(wanted)
        expected: dict[str, list[tuple[int, bytes]]] = {t: [] for t in wanted}
        for topic, t, raw in opened.messages(wanted):
            expected[topic].append((t, raw))
    assert set(bulk) == wanted
    for topic, messages in bulk.items():
        assert list(zip(messages.times_ns.tolist(), messages.blobs(), strict=True)) == expected[topic], topic
    assert any(isinstance(m.rows, np.ndarray) and m.rows.ndim == 2 for m in bulk.values())


def test_a_ros1_bag_the_chunk_reader_cannot_read_is_read_message_by_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rec = recording(0.5)
    bag = build(tmp_path, "ros1", rec, BagSpec(variant="header"))
    with BagFile(bag) as opened:
        streams = resolve_streams({n: i.msgtype for n, i in opened.topics.items()})
        fast = read_series([opened], streams)

        def unsupported(*_: object) -> dict[str, object]:
            raise BulkUnsupported("as if the bag held a connection record at an indexed offset")

        monkeypatch.setattr(BagFile, "bulk_messages", unsupported)
        slow = read_series([opened], streams)
    for stream, s in fast.items():
        np.testing.assert_array_equal(s.receive_ns, slow[stream].receive_ns)
        np.testing.assert_array_equal(s.values, slow[stream].values)


def test_fixed_layout_refuses_messages_that_differ_in_layout() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    name = "geometry_msgs/msg/TwistStamped"
    cls, header_cls, time_cls = (
        store.types[n] for n in (name, "std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    )
    vec = store.types["geometry_msgs/msg/Vector3"]
    twist = store.types["geometry_msgs/msg/Twist"](
        linear=vec(x=1.0, y=2.0, z=3.0), angular=vec(x=4.0, y=5.0, z=6.0)
    )

    def blob(frame_id: str, sec: int) -> bytes:
        msg = cls(header=header_cls(stamp=time_cls(sec=sec, nanosec=7), frame_id=frame_id), twist=twist)
        return bytes(store.serialize_cdr(msg, name))

    same = [blob("base", 1), blob("tool", 2)]
    layout = FixedLayout.of(name, same[0], store)
    records = layout.records(same)
    assert records["header.stamp"]["sec"].tolist() == [1, 2]
    assert records["twist.angular.z"].tolist() == [6.0, 6.0]
    with pytest.raises(NotFixedLayout):
        layout.records([same[0], blob("base_link", 3)])


def test_header_stamps_from_another_clock_fall_back_to_receive_times(tmp_path: Path) -> None:
    rec = recording(1.0)
    rec.header_offset_ns = 3_600_000_000_000  # the robot PC's clock one hour ahead
    bag = write_ros1_bag(tmp_path / "skewed.bag", rec)
    path = import_one(tmp_path, bag)
    sync = frames(path)[topics.SYNC_SAMPLE]
    np.testing.assert_allclose(
        cols(sync, "tcp_speed"), twist_at(rec.tactile_ns - ROBOT_LATENCY_NS), atol=1e-12
    )
    with TrialReader(path) as reader:
        assert "header stamps are +3600.0 s from the bag's receive times" in reader.trial.notes
