"""RecordingSession on the simulated rig: complete trials, ground truth, faults, replay."""

from __future__ import annotations

import io
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
import rtde_control
from rich.console import Console
from scipy.spatial.transform import Rotation, Slerp

from recorder.errors import DeviceNotFoundError
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.sync import SyncConfig
from recorder.trialreplay import replay_trial
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from schemas.types import message_class
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig
from slipkit.devices import SimTakkTileSource, open_robot, open_takktile
from slipkit.recordview import render_status
from tests.conftest import SimRigPool

MS = 1_000_000
RAMP_ACCEL = 0.5  # m/s², the speedL ramps and the speedStop of the `moving` recording


def make_session(rig: SimRig, out_dir: Path, name: str, **rig_overrides: Any) -> RecordingSession:
    config = RecorderConfig(
        out_dir=out_dir,
        trial=TrialInfo(trial_id=name),
        rig=RigConfig(robot_url=rig.robot_url, **rig_overrides),
    )
    return RecordingSession(
        config, takktile=lambda: open_takktile(rig.takktile_url), robot=lambda: open_robot(rig.robot_url)
    )


@dataclass
class Recording:
    result: RecordingResult
    truth: list[WorldSample]
    maneuver_states: int
    live_samples: int
    panel: str


@pytest.fixture(scope="module")
def moving(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Recording:
    """~2.5 s of a slide along x, then a combined slide and rotation about z, with ground truth."""
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    rig.faults.reset()
    out = tmp_path_factory.mktemp("moving")
    with FeedClient(*rig.feed_address) as feed:
        # Before the session: ur-rtde's constructor holds the GIL for ~60 ms (readers would stall).
        ctrl = rtde_control.RTDEControlInterface(rig.host)
        session = make_session(rig, out, "moving")
        live = session.subscribe(maxsize=100_000)
        states = 0
        panel = io.StringIO()
        try:
            session.start()
            time.sleep(0.3)
            for twist, seconds in (([0.05, 0, 0, 0, 0, 0], 1.0), ([-0.03, 0.02, 0, 0, 0, 0.4], 0.8)):
                ctrl.speedL(twist, RAMP_ACCEL)
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    latest = session.latest_robot(max_age_ns=50 * MS)
                    assert latest is not None  # fresh robot state for a force loop
                    session.write_maneuver_state(
                        phase=4, commanded_twist=twist, measured_force_n=latest.tcp_force[2]
                    )
                    states += 1
                    time.sleep(0.02)
            ctrl.speedStop(RAMP_ACCEL)  # ur-rtde's default is 10 m/s²: a 4 ms corner no bound below holds
            Console(file=panel, width=100).print(render_status(session.status(), trial="moving"))
            time.sleep(0.3)
            session.write("/notes", message_class("std_msgs/msg/String")(data="a free-form stream"))
        finally:
            ctrl.stopScript()
            ctrl.disconnect()
            result = session.stop() if session.running else None
        truth = feed.history()
    assert result is not None
    live_samples = sum(len(live.get_nowait()) for _ in range(live.qsize()))  # one batch per tick
    return Recording(result, truth, states, live_samples, panel.getvalue())


def read(path: Path, topic: str) -> pl.DataFrame:
    with TrialReader(path) as reader:
        return reader.frame(topic)


def test_every_frame_once_at_100_hz_and_robot_at_controller_rate(moving: Recording) -> None:
    path = moving.result.path
    assert path.suffix == ".mcap" and path.exists() and moving.result.complete
    raw, sync, robot = (
        read(path, topics.TAKKTILE_RAW),
        read(path, topics.SYNC_SAMPLE),
        read(path, topics.ROBOT_STATE),
    )
    assert sync["takktile_seq"].to_list() == raw["seq"].to_list() == list(range(len(raw)))
    assert sync["seq"].to_list() == list(range(len(sync)))
    assert len(read(path, topics.TAKKTILE_PRESSURE)) == len(raw)
    stamps = sync["stamp_ns"].to_numpy()
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    assert rate == pytest.approx(100.0, rel=0.01)
    ctrl_t = robot["controller_time_s"].to_numpy()
    assert robot["seq"].to_list() == list(range(len(robot)))
    steps = np.rint(np.diff(ctrl_t) / 0.008).astype(int)
    # Python polls ur-rtde's latest package: a starved reader (a loaded 2-core CI machine) can
    # miss one now and then, never take one twice, and counts what it missed ...
    assert (steps >= 1).all() and (steps == 1).mean() > 0.97
    timing = moving.result.timing
    assert timing.dropped["robot"] == (steps - 1).sum()
    # ... so taken plus missed packages run at exactly the controller's 125 Hz
    seen_and_missed = len(ctrl_t) + timing.dropped["robot"]
    assert (seen_and_missed - 1) / (ctrl_t[-1] - ctrl_t[0]) == pytest.approx(125.0, rel=0.002)
    assert sync["robot_valid"].all()
    assert (sync["robot_skew_ns"].to_numpy() == 0).mean() >= 0.99  # bracketed: interpolated, not held


def test_metadata_and_diagnostics(moving: Recording) -> None:
    with TrialReader(moving.result.path) as reader:
        rig, calibration, timing, software = reader.rig, reader.calibration, reader.timing, reader.software
        diagnostics = [m for _, m in reader.messages(topics.DIAGNOSTICS)]
        counts = reader.message_counts()
    assert rig is not None and rig.unit == 0 and rig.rtde_frequency_hz == 125.0
    assert len(rig.takktile_serial) == 28 and rig.alive_map[:2] == (0x3F, 0x3F)  # the chip's serial
    assert rig.takktile_sample_delay_ns == 10_000_000  # a frame arrives a period after its sample
    assert calibration is not None and len(calibration.barometers) == 12
    assert any(b.zero_adc != 0 for b in calibration.barometers)  # tared at connect
    assert timing is not None and timing.samples == counts[topics.SYNC_SAMPLE]
    assert timing.effective_rate_hz == pytest.approx(100.0, rel=0.01)
    # The board holds one frame: one the host did not read in time is never made (a starved
    # machine misses one now and then). The report counts exactly the gaps in the frames' times.
    sample_ns = read(moving.result.path, topics.TAKKTILE_RAW)["sample_ns"].to_numpy()
    periods = np.diff(sample_ns) / 10_000_000
    missed = int((np.rint(periods[periods > 1.5]) - 1).sum())
    assert timing.missed["takktile"] == timing.dropped["takktile"] == missed <= 0.01 * sample_ns.size
    assert timing.reconnects == {"takktile": 0, "robot": 0}
    assert software is not None and software.configuration["sync"]["mode"] == "interpolate"
    names = {s.name for d in diagnostics for s in d.status}
    assert {"slipkit/recorder/takktile", "slipkit/recorder/robot", "slipkit/recorder/sync"} <= names
    assert counts[topics.MANEUVER_STATE] == moving.maneuver_states
    assert counts["/notes"] == 1
    assert moving.live_samples == counts[topics.SYNC_SAMPLE]  # the live-view queue saw them all


def test_live_panel_shows_streams_and_pressures(moving: Recording) -> None:
    for text in ("recording", "takktile", "robot", "sync", "normal force", "p0", "p5", "kPa"):
        assert text in moving.panel


def _truth_at(truth: list[WorldSample], t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, Rotation]:
    stamps = np.array([s.stamp_ns for s in truth], dtype=np.float64)
    pose = np.array([s.tcp_pose for s in truth])
    twist = np.array([s.tcp_twist for s in truth])
    pos = np.stack([np.interp(t_ns, stamps, pose[:, i]) for i in range(3)], axis=1)
    vel = np.stack([np.interp(t_ns, stamps, twist[:, i]) for i in range(6)], axis=1)
    rot = Slerp(stamps, Rotation.from_rotvec(pose[:, 3:]))(t_ns)
    return pos, vel, rot


def _robot_times_and_lateness(moving: Recording) -> tuple[np.ndarray, np.ndarray]:
    """The recorded robot sample times (ns, ascending) and how late (s) each lies against the rig's
    own time of that controller cycle (the feed's stamp of the same controller timestamp)."""
    robot = read(moving.result.path, topics.ROBOT_STATE).sort("sample_ns")
    recorded_t = robot["sample_ns"].to_numpy()
    recorded_us = np.round(robot["controller_time_s"].to_numpy() * 1e6).astype(np.int64)
    truth_us = np.round(np.array([s.controller_time_s for s in moving.truth]) * 1e6).astype(np.int64)
    truth_t = np.array([s.stamp_ns for s in moving.truth], dtype=np.int64)
    _, i, j = np.intersect1d(recorded_us, truth_us, return_indices=True)
    assert i.size > 100  # most cycles seen by both
    late = np.interp(np.arange(recorded_t.size), i, (recorded_t[i] - truth_t[j]) / 1e9)
    return recorded_t, late


def test_interpolated_state_matches_ground_truth(moving: Recording) -> None:
    sync = read(moving.result.path, topics.SYNC_SAMPLE)
    t = sync["stamp_ns"].to_numpy().astype(np.float64)
    inside = (t > moving.truth[0].stamp_ns) & (t < moving.truth[-1].stamp_ns)
    t = t[inside]
    pos, vel, rot = _truth_at(moving.truth, t)
    got_pos = np.stack([sync[f"tcp_pose_{i}"].to_numpy()[inside] for i in range(3)], axis=1)
    got_vel = np.stack([sync[f"tcp_speed_{i}"].to_numpy()[inside] for i in range(6)], axis=1)
    got_rot = Rotation.from_rotvec(np.stack([sync[f"tcp_pose_{i}"].to_numpy()[inside] for i in (3, 4, 5)], 1))
    assert np.abs(got_vel[:, 0]).max() > 0.045  # it did slide at 5 cm/s
    assert np.abs(got_vel[:, 5]).max() > 0.35  # and turn at 0.4 rad/s, near rx = π
    # Errors of a ~1 ms timing mistake: 5 cm/s → 50 µm; 0.5 m/s² ramps → 0.5 mm/s; 0.4 rad/s → 0.4 mrad
    assert np.abs(got_pos - pos).max() < 1e-4
    # Across a ramp's corner a straight line between the two robot samples around a frame is off by
    # up to accel × gap / 4 (1 mm/s at the CB3's 8 ms; more where ur-rtde, which keeps only the
    # newest package, lost some), and a sample placed δ late on the host clock by accel × δ. δ is
    # measured against the rig's own clock: it is the transport delay the clock model has not yet
    # seen the minimum of, small on a quiet machine, a few ms on a starved one (a 2.5 s recording).
    robot_t, late_s = _robot_times_and_lateness(moving)
    assert np.abs(late_s).max() < 0.02  # beyond any transport delay: the clock model is wrong
    after = np.clip(np.searchsorted(robot_t, t, side="right"), 1, robot_t.size - 1)
    gap_s = (robot_t[after] - robot_t[after - 1]) / 1e9
    late = np.maximum(np.abs(late_s[after]), np.abs(late_s[after - 1]))
    bound = np.maximum(3e-3, RAMP_ACCEL * (gap_s / 4 + late) + 1e-3)  # 3 mm/s: a quiet machine's
    speed_error = np.abs(got_vel[:, :3] - vel[:, :3]).max(axis=1)
    worst = int(np.argmax(speed_error - bound))
    assert np.all(speed_error < bound), (speed_error[worst], gap_s[worst], late[worst])
    assert np.median(np.abs(got_vel[:, :3] - vel[:, :3])) < 2e-4
    assert (got_rot.inv() * rot).magnitude().max() < 1e-3


def test_takktile_unplug_and_replug_records_the_gap(sim_rig: SimRig, tmp_path: Path) -> None:
    device = open_takktile(sim_rig.takktile_url)
    assert isinstance(device, SimTakkTileSource)
    session = RecordingSession(
        RecorderConfig(
            out_dir=tmp_path, trial=TrialInfo(trial_id="unplug"), rig=RigConfig(robot_url=sim_rig.robot_url)
        ),
        takktile=device,
        robot=open_robot(sim_rig.robot_url),
    )
    session.start()
    time.sleep(0.5)
    device.backend.unplug()
    time.sleep(0.4)
    assert not session.status().streams["takktile"].connected
    device.backend.replug()
    deadline = time.monotonic() + 5
    while not session.status().streams["takktile"].connected and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)
    result = session.stop()
    assert result.complete
    assert result.timing.reconnects["takktile"] == 1 and result.timing.gaps["takktile"] >= 1
    raw, sync = read(result.path, topics.TAKKTILE_RAW), read(result.path, topics.SYNC_SAMPLE)
    assert sync["takktile_seq"].to_list() == raw["seq"].to_list()
    assert np.diff(raw["receive_ns"].to_numpy()).max() > 300 * MS  # the gap is in the data ...
    with TrialReader(result.path) as reader:
        events = [
            (s.name, dict((kv.key, kv.value) for kv in s.values))
            for _, d in reader.messages(topics.DIAGNOSTICS)
            for s in d.status
        ]
    kinds = [v.get("event") for name, v in events if name == "slipkit/recorder/takktile"]
    assert "lost" in kinds and "reconnected" in kinds  # ... and in /diagnostics


def test_rtde_drop_mid_trial_records_the_gap(sim_rig: SimRig, tmp_path: Path) -> None:
    session = make_session(sim_rig, tmp_path, "drop")
    session.start()
    time.sleep(0.5)
    sim_rig.faults.drop_rtde()
    time.sleep(0.8)
    result = session.stop()
    assert result.complete
    assert result.timing.reconnects["robot"] == 1 and result.timing.gaps["robot"] >= 1
    robot, sync = read(result.path, topics.ROBOT_STATE), read(result.path, topics.SYNC_SAMPLE)
    assert len(sync) == len(read(result.path, topics.TAKKTILE_RAW))
    steps = np.diff(robot["controller_time_s"].to_numpy())
    assert steps.max() > 1.5 * 0.008  # packages missing while reconnecting (one or more periods) ...
    assert (steps > 0).all()  # ... and none duplicated
    # Frames sampled in the gap are interpolated across it (skew 0), or hold the last state
    # before it (skew = age) when the gap is over max_bracket_ns or its far side came later than
    # max_wait_ns; either way their age reaches back to the last package before it.
    sample_ns = robot["sample_ns"].to_numpy()
    i = int(np.argmax(np.diff(sample_ns)))
    start, end = int(sample_ns[i]), int(sample_ns[i + 1])
    stamps = sync["stamp_ns"].to_numpy()
    inside = (stamps > start) & (stamps < end)
    assert inside.any()
    ages, skews = sync["robot_age_ns"].to_numpy()[inside], sync["robot_skew_ns"].to_numpy()[inside]
    assert np.array_equal(ages, stamps[inside] - start)
    assert ((skews == 0) | (skews == ages)).all()
    if end - start > 50 * MS:
        assert (skews == ages).all()


def test_start_fails_cleanly_without_a_board(sim_rig: SimRig, tmp_path: Path) -> None:
    session = RecordingSession(
        RecorderConfig(
            out_dir=tmp_path, trial=TrialInfo(trial_id="noboard"), rig=RigConfig(robot_url=sim_rig.robot_url)
        ),
        takktile=lambda: open_takktile("takktile://usb"),
        robot=lambda: open_robot(sim_rig.robot_url),
    )
    with pytest.raises(DeviceNotFoundError, match="TakkTile"):
        session.start()
    assert list(tmp_path.iterdir()) == []


# -- replay -----------------------------------------------------------------------------------
REPLAYED_COLUMNS = [
    "takktile_seq",
    "robot_seq",
    "stamp_ns",
    "robot_valid",
    "robot_age_ns",
    "robot_skew_ns",
    *[f"tcp_pose_{i}" for i in range(6)],
    *[f"tcp_speed_{i}" for i in range(6)],
    *[f"pressure_zeroed_kpa_{i}" for i in range(6)],
]


def replay_recording(
    path: Path, out_dir: Path, *, tick_ns: int | None = None
) -> tuple[RecordingResult, float]:
    """`replay_trial`, and its frames per second (reading the trial included).

    `tick_ns`: the replay's tick (default `SyncConfig.replay_tick_ns`; 10 ms = every deadline).
    """
    sync = None if tick_ns is None else SyncConfig(replay_tick_ns=tick_ns)
    started = time.perf_counter()
    result = replay_trial(path, out_dir, trial_id="replayed", sync=sync)
    return result, result.timing.samples / (time.perf_counter() - started)


def test_replay_reproduces_the_recorded_sync_stream(moving: Recording, tmp_path: Path) -> None:
    sync = read(moving.result.path, topics.SYNC_SAMPLE)
    result, frames_per_s = replay_recording(moving.result.path, tmp_path)
    assert result.complete and result.timing.samples == len(sync)
    again = read(result.path, topics.SYNC_SAMPLE)
    assert len(again) == len(sync)
    assert again.select(REPLAYED_COLUMNS).equals(sync.select(REPLAYED_COLUMNS))
    assert frames_per_s > 1000  # far faster than real time (the benchmark has figures)
    assert math.isclose(result.timing.effective_rate_hz, moving.result.timing.effective_rate_hz, rel_tol=1e-9)


def test_replay_ticks_give_the_sync_samples_of_one_tick_per_period(sim_rig: SimRig, tmp_path: Path) -> None:
    """Real robot data with stalls (frames that waited, timed out or were held): a replay ticking
    once a second decides every frame as one ticking every 10 ms (`recorder.replaygrid`).

    (A replay cannot promise the live loop's own decisions for frames whose bracket arrived just
    around `max_wait_ns`: those depend on the live ticks' phase and lateness, which a trial does
    not record.)
    """
    sim_rig.faults.reset()
    session = make_session(sim_rig, tmp_path, "stall")
    session.start()
    time.sleep(0.3)
    for seconds in (0.036, 0.04, 0.044, 0.12):  # all shorter than the stale timeout: the link stays up
        sim_rig.faults.stall(seconds)
        time.sleep(0.3)
    recorded = session.stop()
    assert recorded.complete and recorded.timing.reconnects["robot"] == 0
    replays = []
    for tick_ns in (10 * MS, None):
        out = tmp_path / f"replayed-{tick_ns}"
        out.mkdir()
        replays.append(
            read(replay_recording(recorded.path, out, tick_ns=tick_ns)[0].path, topics.SYNC_SAMPLE)
        )
    fine, coarse = replays
    assert len(fine.filter(pl.col("robot_skew_ns") > 30 * MS)) >= 3  # frames that gave up waiting
    assert coarse.select(REPLAYED_COLUMNS).equals(fine.select(REPLAYED_COLUMNS))
