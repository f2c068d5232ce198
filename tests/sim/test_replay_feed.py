"""The replay rig's timeline (sim/replay_feed.py) on a trial built in memory: no processes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from recorder.mpl115a2 import decode_coefficients, pressure_kpa
from sim.replay_feed import ReplayFeed
from sim.replay_packets import decode_calibration, decode_frame, encode_frame
from sim.replay_trial import RecordedTrial
from sim.takktile_chips import coefficient_memory

MS = 1_000_000
T0 = 5_000 * MS  # the recording's clock around its first samples
START = 90_000 * MS  # the rig's clock when the replay starts


def trial(n_robot: int = 40, n_frames: int = 30) -> RecordedTrial:
    """A turn of 0.8 rad about z near the rotation vector's π wrap, and a slide along x."""
    rng = np.random.default_rng(1)
    robot_ns = T0 + np.arange(n_robot, dtype=np.int64) * 8 * MS + rng.integers(0, MS, n_robot)
    angle = np.linspace(0.0, 0.8, n_robot)
    rotations = Rotation.from_rotvec(np.c_[np.full(n_robot, np.pi), np.zeros(n_robot), np.zeros(n_robot)])
    rotations = Rotation.from_rotvec(np.c_[np.zeros((n_robot, 2)), angle]) * rotations
    pose = np.c_[
        np.linspace(0.4, 0.45, n_robot), np.full(n_robot, -0.3), np.full(n_robot, 0.2), rotations.as_rotvec()
    ]
    k = 12
    frame_ns = T0 + 3 * MS + np.arange(n_frames, dtype=np.int64) * 10 * MS
    alive_map = (0x3F, 0x3F, 0, 0, 0, 0, 0, 0)
    return RecordedTrial(
        path=Path("in-memory.mcap"),
        robot_ns=robot_ns,
        tcp_pose=pose,
        tcp_speed=rng.normal(size=(n_robot, 6)),
        tcp_force=rng.normal(size=(n_robot, 6)),
        frame_ns=frame_ns,
        padc=rng.integers(200, 800, (n_frames, k)).astype(np.int32),
        tadc=np.full((n_frames, k), 498, np.int32),
        alive_map=alive_map,
        coefficient_bytes=coefficient_memory(a0=[2000.0] * k, b1=[-2.4] * k, b2=[-0.9] * k, c12=[8e-4] * k),
        serial="REPLAYED",
        unit=0,
        controller_version="URSoftware 5.11.1.108318 (Jan 01 2024)",
    )


def test_the_arm_is_each_recorded_sample_at_its_time_and_slerped_between() -> None:
    t = trial()
    feed = ReplayFeed(t)
    feed.start(START)
    slerp = Slerp(t.robot_ns, Rotation.from_rotvec(t.tcp_pose[:, 3:]))
    for i in (0, 7, 20, 39):
        arm = feed.robot(START + int(t.robot_ns[i]) - t.t0_ns)
        assert np.allclose(arm.tcp_pose, t.tcp_pose[i], atol=1e-12)
        assert np.allclose(arm.tcp_force, t.tcp_force[i], atol=1e-12)
    for when in np.linspace(t.robot_ns[0], t.robot_ns[-1], 77).astype(np.int64):
        arm = feed.robot(START + int(when) - t.t0_ns)
        pose = np.array(arm.tcp_pose)
        assert np.allclose(
            pose[:3], [np.interp(when, t.robot_ns, t.tcp_pose[:, j]) for j in range(3)], atol=1e-12
        )
        error = (Rotation.from_rotvec(pose[3:]) * slerp(when).inv()).magnitude()
        assert error < 1e-9
        assert np.allclose(arm.tcp_speed, [np.interp(when, t.robot_ns, t.tcp_speed[:, j]) for j in range(6)])
    before, after = feed.robot(START - 5 * MS), feed.robot(START + 10_000 * MS)
    assert before.tcp_pose == tuple(t.tcp_pose[0]) and after.tcp_pose == tuple(t.tcp_pose[-1])
    assert feed.finished(START + 10_000 * MS) and not feed.finished(START + t.duration_ns)


def test_frames_are_sent_once_each_ahead_of_their_time_and_loop() -> None:
    t = trial(n_frames=30)
    feed = ReplayFeed(t, loop=True, lead_ns=20 * MS)
    feed.start(START)
    sent = []
    for now in range(START, START + 3 * feed.pass_ns, 2 * MS):
        for frame in feed.due_frames(now):
            assert frame.counts.stamp_ns <= now + 20 * MS
            sent.append(frame)
    indices = [f.index for f in sent]
    assert indices[:30] == list(range(30)) and indices[30:60] == list(range(30))
    stamps = [f.counts.stamp_ns for f in sent]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert stamps[0] == START + int(t.frame_ns[0]) - t.t0_ns and stamps[30] - stamps[0] == feed.pass_ns
    assert feed.pass_ns == t.duration_ns + 10 * MS
    assert sent[31].counts.padc == tuple(t.padc[1].tolist()) and sent[31].loop == 1
    once = ReplayFeed(t)
    once.start(START)
    assert (
        len(once.due_frames(START + 10 * feed.pass_ns)) == 30
        and once.due_frames(START + 11 * feed.pass_ns) == []
    )


def test_the_feed_packets_carry_the_board_and_frames_to_the_client() -> None:
    t = trial()
    feed = ReplayFeed(t)
    feed.start(START)
    greeting = feed.greeting()
    board = decode_calibration(greeting[: len(greeting) - len(encode_frame(feed.due_frames(START)[0]))])
    assert board.alive_map == t.alive_map and board.coefficient_bytes == t.coefficient_bytes
    assert board.serial == "REPLAYED"
    frame = feed.due_frames(START + 100 * MS)[0]
    assert decode_frame(encode_frame(frame)) == frame


def test_an_e_series_trial_is_told_apart() -> None:
    assert trial().e_series
    cb3 = RecordedTrial(
        **{**trial().__dict__, "controller_version": "URSoftware 3.15.7.106331 (Jan 01 2024)"}
    )
    assert not cb3.e_series


@pytest.mark.parametrize("loop", [False, True])
def test_status_says_where_the_replay_is(loop: bool) -> None:
    feed = ReplayFeed(trial(), loop=loop)
    assert feed.status(START) == {"trial": "in-memory.mcap", "started": False}
    feed.start(START)
    status = feed.status(START + 100 * MS)
    assert status["position_s"] == pytest.approx(0.1) and status["finished"] is False
    late = feed.status(START + 10 * feed.pass_ns + 50 * MS)
    assert late["finished"] is (not loop) and late["pass"] == (10 if loop else 0)


def test_the_world_packet_carries_the_recorded_arm_and_the_unit_rows_pressures() -> None:
    t = trial()
    feed = ReplayFeed(t)
    feed.start(START)
    now = START + int(t.frame_ns[4]) - t.t0_ns + 2 * MS  # frame 4 is the current one
    arm = feed.robot(now)
    world = feed.world_state(now, arm)
    chips = decode_coefficients(t.coefficient_bytes[: 6 * 8])  # row 0: the unit
    want = pressure_kpa(t.padc[4, :6], t.tadc[4, :6], chips)
    assert np.allclose(world.pressure_kpa, want, rtol=0, atol=1e-12)
    assert world.tcp_pose == arm.tcp_pose and world.contact_wrench == arm.tcp_force
    assert not (world.in_contact or world.slipping)
