"""The replay rig (`slipkit sim --replay TRIAL`): a recorded trial served to the real clients.

The source trial is recorded here from the simulated rig while the arm slides and turns; the
ground truth of every check is that file, read independently of the replay code (numpy and
scipy's Slerp for the interpolation, exact count equality for the barometers).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import polars as pl
import pytest
import rtde_control
import rtde_receive
from scipy.spatial.transform import Rotation, Slerp

from recorder.takktile import TakkTileConfig, TakkTileDriver
from schemas import topics
from schemas.metadata import Calibration, TrialInfo
from schemas.trial import TrialReader, TrialWriter
from sim.launcher import SimRig, SimRigConfig, find_free_host
from sim.replay_trial import RecordedTrial, ReplayTrialError
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from sim.takktile_board import EmulatedTakkTileBackend
from tests.cli import assert_clean_error, slipkit
from tests.conftest import SimRigPool
from tests.recorder.test_record import make_session
from tests.wait import wait_until

NS = 1_000_000_000


@dataclass(frozen=True)
class Source:
    path: Path
    robot: pl.DataFrame  # /robot/state
    raw: pl.DataFrame  # /takktile/raw
    pressure: pl.DataFrame  # /takktile/pressure
    sync: pl.DataFrame  # /sync/sample
    calibration: Calibration
    k: int  # alive barometers


def read(path: Path) -> tuple[dict[str, pl.DataFrame], Calibration]:
    with TrialReader(path) as reader:
        frames = {t: reader.frame(t) for t in (topics.ROBOT_STATE, topics.TAKKTILE_RAW,
                                                topics.TAKKTILE_PRESSURE, topics.SYNC_SAMPLE)}  # fmt: skip
        calibration = reader.calibration
    assert calibration is not None
    return frames, calibration


@pytest.fixture(scope="module")
def source(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Source:
    """~2.2 s from the simulated rig: at rest, a slide along x with a turn about z, at rest."""
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    rig.faults.reset()
    out = tmp_path_factory.mktemp("replay-source")
    ctrl = rtde_control.RTDEControlInterface(rig.host)  # before the session: it holds the GIL
    session = make_session(rig, out, "source")
    try:
        session.start()
        time.sleep(0.4)  # the arm at rest, then it moves: driving the motion, not waiting on it
        ctrl.speedL([0.04, -0.02, 0, 0, 0, 0.5], 0.5)
        time.sleep(1.2)
        ctrl.speedStop()
        time.sleep(0.4)
    finally:
        ctrl.stopScript()
        ctrl.disconnect()
        result = session.stop()
    frames, calibration = read(result.path)
    return Source(result.path, frames[topics.ROBOT_STATE], frames[topics.TAKKTILE_RAW],
                  frames[topics.TAKKTILE_PRESSURE], frames[topics.SYNC_SAMPLE], calibration,
                  len(calibration.barometers))  # fmt: skip


@pytest.fixture
def replay_rig(source: Source) -> Iterator[SimRig]:
    """A looping e-Series replay rig of the source trial."""
    with SimRig(SimRigConfig(controller="e-series", replay=source.path, loop=True)) as rig:
        yield rig


def counts(frame: pl.DataFrame, k: int, name: str = "pressure_adc") -> npt.NDArray[np.int64]:
    return frame.select([f"{name}_{i}" for i in range(k)]).to_numpy().astype(np.int64)


def match_frames(got: npt.NDArray[np.int64], recorded: npt.NDArray[np.int64]) -> list[int]:
    """For each received frame, the recorded frame with the same counts: the first such at or
    after the previous match, or, after the trial's end, from its start again (a loop)."""
    out: list[int] = []
    previous = 0
    for row in got:
        hits = np.flatnonzero((recorded == row).all(axis=1))
        assert hits.size, f"a frame whose counts no recorded frame has: {row}"
        later = hits[hits >= previous]
        previous = int(later[0]) if later.size else int(hits[0])
        out.append(previous)
    return out


def expected_pose(source: Source, t_ns: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.float64], Rotation]:
    """The recorded arm at recorded times `t_ns` (clamped to the samples): linear, slerp."""
    ns = source.robot["sample_ns"].to_numpy()
    pose = source.robot.select([f"tcp_pose_{i}" for i in range(6)]).to_numpy()
    t = np.clip(t_ns, ns[0], ns[-1])
    position = np.stack([np.interp(t, ns, pose[:, i]) for i in range(3)], axis=1)
    return position, Slerp(ns, Rotation.from_rotvec(pose[:, 3:]))(t)


def pass_offset_ns(source: Source, controller_time_s: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """The recorded time a replay controller's `timestamp` stands for: its first cycle is the
    trial's first sample, and a looping pass lasts the trial plus one frame period."""
    trial = RecordedTrial.load(source.path)
    pass_ns = trial.duration_ns + trial.frame_period_ns
    elapsed = np.rint(controller_time_s * NS).astype(np.int64)
    return trial.t0_ns + np.minimum(elapsed % pass_ns, trial.duration_ns)


@pytest.mark.slow
def test_the_source_trial_moves(source: Source) -> None:
    pose = source.robot.select(["tcp_pose_0", "tcp_pose_1"]).to_numpy()
    assert np.ptp(pose[:, 0]) > 0.02 and source.k == 12 and source.raw.height > 150


@pytest.mark.slow
def test_ur_rtde_reads_the_recorded_pose(source: Source, replay_rig: SimRig) -> None:
    receive = rtde_receive.RTDEReceiveInterface(replay_rig.host)
    try:
        seen: dict[float, list[float]] = {}
        trial = RecordedTrial.load(source.path)

        def covered() -> bool:
            before, pose = receive.getTimestamp(), receive.getActualTCPPose()
            if receive.getTimestamp() == before:  # both from one package (the getters are separate)
                seen[before] = pose
            return bool(seen) and max(seen) > trial.duration_ns / NS + 0.3

        wait_until(covered, what="RTDE samples over a whole pass of the trial", poll_s=0.004)
    finally:
        receive.disconnect()
    stamps = np.array(sorted(seen))
    poses = np.array([seen[s] for s in stamps])
    position, rotation = expected_pose(source, pass_offset_ns(source, stamps))
    assert np.ptp(poses[:, 0]) > 0.02  # the served arm moves as recorded
    assert np.abs(poses[:, :3] - position).max() < 1e-6
    angle = (Rotation.from_rotvec(poses[:, 3:]) * rotation.inv()).magnitude()
    assert angle.max() < 1e-6


@pytest.mark.slow
def test_the_board_serves_the_recorded_counts_and_coefficients(source: Source, replay_rig: SimRig) -> None:
    backend = EmulatedTakkTileBackend.from_feed(*replay_rig.feed_address)
    driver = TakkTileDriver(TakkTileConfig(), backend=backend)
    try:
        driver.connect()
        frames = [driver.read_frame() for _ in range(120)]
        recorded_coefficients = driver.calibration().barometers
    finally:
        driver.close()
        backend.close()
    with TrialReader(source.path) as reader:
        rig = reader.rig
    assert rig is not None and backend.board().serial == rig.takktile_serial
    assert backend.board().bitmap == rig.alive_map
    for got, want in zip(recorded_coefficients, source.calibration.barometers, strict=True):
        assert (got.row, got.column, got.a0, got.b1, got.b2, got.c12) == (
            want.row, want.column, want.a0, want.b1, want.b2, want.c12,
        )  # fmt: skip
        assert got.coefficients_of == want.coefficients_of
    padc = np.array([f.pressure_adc for f in frames], dtype=np.int64)
    tadc = np.array([f.temperature_adc for f in frames], dtype=np.int64)
    both = np.concatenate([padc, tadc], axis=1)
    recorded = np.concatenate(
        [counts(source.raw, source.k), counts(source.raw, source.k, "temperature_adc")], axis=1
    )
    matched = np.array(match_frames(both, recorded))
    steps = np.diff(matched)
    forward = steps[steps >= 0]  # a loop's restart steps back
    # At the recorded rate, one recorded frame per frame: only where the board's conversions fall
    # within the recording's stamp jitter of a frame's time is one repeated and the next skipped.
    assert set(forward.tolist()) <= {0, 1, 2} and abs(forward.mean() - 1) < 0.05, steps
    assert np.mean(forward == 1) > 0.75, steps


@pytest.mark.slow
def test_an_arm_under_replay_takes_no_program(source: Source) -> None:
    """e-Series: local control, which ur-rtde refuses at once; CB3 (no such switch): the program
    sent to the script port never starts."""
    with (
        SimRig(SimRigConfig(controller="e-series", replay=source.path)) as rig,
        pytest.raises(RuntimeError, match="remote control"),
    ):
        rtde_control.RTDEControlInterface(rig.host)
    with SimRig(SimRigConfig(controller="cb3", replay=source.path)) as rig:
        with socket.create_connection((rig.host, 30002), timeout=5) as sock:
            sock.sendall(b"def prog():\n  speedl([0.1,0,0,0,0,0], 0.5, 10)\nend\nprog()\n")
        status = wait_until(lambda: (s := rig.faults.status())["programs_refused"] and s, what="the refusal")
        assert status["runtime_state"] == 1 and status["programs_received"] == 0  # STOPPED


@pytest.mark.slow
def test_record_against_the_replay_rig_reproduces_the_source(source: Source, tmp_path: Path) -> None:
    with SimRig(SimRigConfig(controller="cb3", replay=source.path, loop=True)) as rig:
        result = slipkit("record", str(tmp_path), "--robot", rig.robot_url, "--takktile", rig.takktile_url,
                         "--duration", "3", "--trial", "replayed")  # fmt: skip
    assert result.code == 0, result
    got, got_calibration = read(tmp_path / "replayed.mcap")
    k = source.k
    raw = got[topics.TAKKTILE_RAW]
    matched = match_frames(counts(raw, k), counts(source.raw, k))
    assert len(set(matched)) > 0.9 * source.raw.height  # the trial's frames, every one
    # The recorder's compensation reproduces the recorded kPa, frame for frame.
    kpa = [f"pressure_kpa_{i}" for i in range(k)]
    got_kpa = got[topics.TAKKTILE_PRESSURE].select(kpa).to_numpy()
    want_kpa = source.pressure.select(kpa).to_numpy()[matched]
    assert np.abs(got_kpa - want_kpa).max() < 1e-9
    # Zeroed counts (the unit's, in /sync/sample) differ only by the two recordings' tares: with
    # each tare added back they are the same Padc, sample for sample.
    unit = [i for i, b in enumerate(source.calibration.barometers) if b.row == 0]
    zero_got = np.array([got_calibration.barometers[i].zero_adc for i in unit])
    zero_src = np.array([source.calibration.barometers[i].zero_adc for i in unit])
    zc = [f"pressure_zeroed_counts_{i}" for i in range(6)]
    source_of = dict(zip(raw["seq"].to_list(), source.raw["seq"].to_numpy()[matched].tolist(), strict=True))
    src_zeroed = dict(
        zip(source.sync["takktile_seq"].to_list(), source.sync.select(zc).to_numpy(), strict=True)
    )
    sync = got[topics.SYNC_SAMPLE]
    pairs = [
        (row, src_zeroed[source_of[seq]])
        for seq, row in zip(sync["takktile_seq"].to_list(), sync.select(zc).to_numpy(), strict=True)
        if source_of.get(seq) in src_zeroed
    ]
    assert len(pairs) > 0.9 * sync.height
    have, want = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    assert np.array_equal(have + zero_got, want + zero_src)
    # The arm: each recorded RTDE sample is the source's at the time its controller clock says.
    robot = got[topics.ROBOT_STATE]
    pose = robot.select([f"tcp_pose_{i}" for i in range(6)]).to_numpy()
    position, rotation = expected_pose(source, pass_offset_ns(source, robot["controller_time_s"].to_numpy()))
    assert np.ptp(pose[:, 0]) > 0.02
    assert np.abs(pose[:, :3] - position).max() < 1e-6
    assert (Rotation.from_rotvec(pose[:, 3:]) * rotation.inv()).magnitude().max() < 1e-6


# -- trials it refuses -----------------------------------------------------------------------


def _without_calibration(source: Path, out: Path) -> Path:
    """The source's raw streams and rig in a trial whose calibration record is empty."""
    with TrialReader(source) as reader:
        channels = {c.channel_id: (c.topic, c.typename) for c in reader.channels.values()}
        messages = list(reader.iter_raw())
        rig = reader.rig
    with TrialWriter(out, trial=TrialInfo(trial_id="uncalibrated"), rig=rig, calibration=Calibration()) as w:
        for log_time, channel_id, data in messages:
            topic, typename = channels[channel_id]
            if topic in (topics.ROBOT_STATE, topics.TAKKTILE_RAW):
                w.write_cdr_many(topic, typename, [data], np.array([log_time], dtype=np.int64))
    return out


def test_trials_it_cannot_replay_are_refused(tmp_path: Path) -> None:
    missing = tmp_path / "missing.mcap"
    no_robot = write_synthetic_trial(
        tmp_path / "synthetic.mcap", SyntheticTrial(duration_s=2, raw_streams=True)
    )
    partial = tmp_path / "cut.mcap.partial"
    partial.write_bytes(no_robot.read_bytes()[:4000])
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(no_robot.read_bytes()[:4000])
    cases = {
        missing: "no such file",
        partial: "never finished",
        truncated: "unfinished trial",
        no_robot: "no /robot/state messages",
    }
    for path, message in cases.items():
        with pytest.raises(ReplayTrialError, match=message):
            RecordedTrial.load(path)
    assert_clean_error(slipkit("sim", "--replay", str(truncated)), "slipkit recover")
    assert_clean_error(slipkit("sim", "--loop"), "--replay TRIAL")


@pytest.mark.slow
def test_a_trial_without_calibration_is_refused(source: Source, tmp_path: Path) -> None:
    path = _without_calibration(source.path, tmp_path / "uncalibrated.mcap")
    with pytest.raises(ReplayTrialError, match=r"no coefficients for \[\(0, 0\)"):
        RecordedTrial.load(path)


@pytest.mark.slow
def test_the_sim_command_ends_after_the_trial(source: Source) -> None:
    tried: tuple[str, ...] = ()
    for _attempt in range(3):  # another rig on this machine may take the address meanwhile
        tried += (find_free_host(first=100, skip=tried),)
        result = slipkit("sim", "--replay", str(source.path), "--host", tried[-1], timeout=60)
        if "pick another" not in result.err:
            break
    assert result.code == 0, result
    assert "replay finished" in result.err
