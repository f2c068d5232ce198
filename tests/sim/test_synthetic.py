"""The synthetic-trial builder: its vectorised encoding is the typestore's, message for message."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from schemas import topics
from schemas.trial import TrialReader
from schemas.types import deserialize, message_class, serialize
from sim.synthetic import (
    SYNC_TYPE,
    WALL_ANCHOR_NS,
    SyntheticTrial,
    encode_rows,
    synthetic_streams,
    template,
    write_synthetic_trial,
)
from sim.synthetic_maneuver import messages, script
from sim.synthetic_maneuver import write_trial as write_maneuver
from sim.synthetic_phases import TrialSpec, slide, static, write_trial

FRAME = "fingertip"


def test_encode_rows_equals_serializing_each_message() -> None:
    streams = synthetic_streams(SyntheticTrial(duration_s=0.2))
    header_cls = message_class("std_msgs/msg/Header")
    time_cls = message_class("builtin_interfaces/msg/Time")
    wall = streams.stamp_ns + 1_700_000_000_000_000_000
    rows = encode_rows(
        SYNC_TYPE, template(SYNC_TYPE, header_cls(stamp=time_cls(sec=0, nanosec=0), frame_id=FRAME)),
        {"header_stamp_ns": wall, **streams.sync},
    )  # fmt: skip
    for k, row in enumerate(rows):
        stamp = int(wall[k])
        values = {name: column[k] for name, column in streams.sync.items()}
        expected = message_class(SYNC_TYPE)(
            header=header_cls(stamp=time_cls(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=FRAME),
            sync_mode=0, robot_skew_ns=0,
            **{name: (v.item() if np.ndim(v) == 0 else v) for name, v in values.items()},
        )  # fmt: skip
        assert row == serialize(expected, SYNC_TYPE), k


def test_a_trial_holds_the_streams_in_sample_order_on_its_virtual_clock(tmp_path: Path) -> None:
    spec = TrialSpec(
        trial_id="t", phases=[static(30), slide(20, 0.05, 90.0)], with_maneuver=True, gaps_after=[9]
    )
    with TrialReader(write_trial(tmp_path, spec)) as reader:
        sync = reader.frame(topics.SYNC_SAMPLE)
        state = reader.frame(topics.MANEUVER_STATE)
        sync_id = reader.channels[topics.SYNC_SAMPLE].channel_id
        log_times = [t for t, channel, _ in reader.iter_raw() if channel == sync_id]
    assert sync.height == state.height == 50
    stamps = sync.get_column("stamp_ns").to_numpy()
    assert np.diff(stamps)[9] == 5 * np.diff(stamps)[0]  # the gap after row 9
    assert (sync.get_column("tcp_speed_1").to_numpy()[30:] == -0.05).all()  # sensor +y is base -y
    assert (state.get_column("stamp_ns").to_numpy() < stamps).all()  # each state leads its sample
    # the virtual clock starts at 0 on the fixed wall anchor, so log time = anchor + stamp
    np.testing.assert_array_equal(np.asarray(log_times) - WALL_ANCHOR_NS, stamps)


def test_the_live_messages_are_the_trial_s_messages(tmp_path: Path) -> None:
    write_maneuver(tmp_path / "m.mcap")
    with TrialReader(tmp_path / "m.mcap") as reader:
        written = [
            deserialize(bytes(data), SYNC_TYPE)
            for _, channel, data in reader.iter_raw()
            if channel == reader.channels[topics.SYNC_SAMPLE].channel_id
        ]
    live = [sync for _, sync, _ in messages(script(), 1_000_000)]
    assert len(written) == len(live)
    for ours, theirs in zip(written, live, strict=True):
        assert ours.stamp_ns == theirs.stamp_ns
        np.testing.assert_array_equal(ours.pressure_kpa, theirs.pressure_kpa)
        np.testing.assert_array_equal(ours.tcp_pose, theirs.tcp_pose)


def test_the_default_trial_is_what_sim_synthetic_promises(tmp_path: Path) -> None:
    path = write_synthetic_trial(tmp_path / "s.mcap", SyntheticTrial(duration_s=1.0, raw_streams=True))
    with TrialReader(path) as reader:
        counts = reader.message_counts()
    assert (
        counts[topics.SYNC_SAMPLE] == counts[topics.TAKKTILE_RAW] == counts[topics.TAKKTILE_PRESSURE] == 100
    )
