"""Issue 14, the board as its firmware makes it (docs/takktile-firmware.md), end to end.

The recorder runs in-process against the simulated rig, the TakkTile through the real pyusb path
onto the firmware-faithful emulated board; ground truth is the board's own record of when each
frame's barometers sampled (`EmulatedBoard.frame_truth()`). Each test fails on the main before
issue 14: its emulator queued frames and sampled at send time, never hung, streamed below 3.8 Hz.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from sim.launcher import SimRig
from sim.takktile_firmware import FrameTruth, true_sample_times
from slipkit.devices import SimTakkTileSource, open_robot, open_takktile
from tests.cli import assert_clean_error, slipkit

MS = 1_000_000
STALL_S = 0.05
STALL_EVERY = 40  # frames


def stalling(read: Callable[[int], object], every: int) -> Callable[[int], object]:
    """The host's reader away for STALL_S every `every` frames (a GC pause, a busy machine).
    The stall is the host's, so it sits above pyusb; the board reacts as its firmware does."""
    count = 0

    def read_with_stalls(timeout_ms: int) -> object:
        nonlocal count
        count += 1
        if count % every == 0:
            time.sleep(STALL_S)
        return read(timeout_ms)

    return read_with_stalls


Fault = Callable[[SimTakkTileSource], None]


def record(
    rig: SimRig, out: Path, name: str, seconds: float, during: Fault | None = None, *, stall_every: int = 0
) -> tuple[RecordingResult, list[FrameTruth]]:
    device = open_takktile(rig.takktile_url)
    assert isinstance(device, SimTakkTileSource)
    if stall_every:
        device.read = stalling(device.read, stall_every)  # type: ignore[method-assign]
    config = RecorderConfig(
        out_dir=out, trial=TrialInfo(trial_id=name), rig=RigConfig(robot_url=rig.robot_url)
    )
    session = RecordingSession(config, takktile=device, robot=lambda: open_robot(rig.robot_url))
    session.start()
    try:
        if during is not None:
            time.sleep(seconds / 2)
            during(device)
            time.sleep(seconds / 2)
        else:
            time.sleep(seconds)
    finally:
        result = session.stop()
    return result, device.backend.board().frame_truth()


def read(path: Path, topic: str) -> pl.DataFrame:
    with TrialReader(path) as reader:
        return reader.frame(topic)


@pytest.mark.slow
def test_a_host_stall_is_a_counted_gap_and_stamps_stay_on_the_true_sample_times(
    sim_rig: SimRig, tmp_path: Path
) -> None:
    result, truth = record(sim_rig, tmp_path, "stalls", 4.0, stall_every=STALL_EVERY)
    raw, sync = read(result.path, topics.TAKKTILE_RAW), read(result.path, topics.SYNC_SAMPLE)
    assert sync["takktile_seq"].to_list() == raw["seq"].to_list()  # every frame synced once
    true = true_sample_times(truth, raw["receive_ns"].to_numpy())
    by_seq = dict(zip(raw["seq"].to_list(), true.tolist(), strict=True))
    error_ms = (sync["stamp_ns"].to_numpy() - np.array([by_seq[s] for s in sync["takktile_seq"]])) / MS
    receipt_ms = (raw["receive_ns"].to_numpy() - true) / MS
    # Within ±1 ms of when the barometers sampled, across the stalls (the error is the host's
    # latency in stamping two frames in a row: a loaded machine has a tail); uncorrected, a
    # period late.
    assert float(np.median(np.abs(error_ms))) < 0.5, error_ms
    # The tail is the host's: within 1 ms, or (on a loaded machine) no wider than the jitter of the
    # receipts themselves around the one-period delay the stamps correct.
    host_jitter_ms = float(np.percentile(np.abs(receipt_ms - 10.0), 90))
    assert float(np.percentile(np.abs(error_ms), 90)) < max(1.0, host_jitter_ms), (error_ms, host_jitter_ms)
    assert float(np.median(receipt_ms)) > 9.0
    # A stall is a gap of frames the board never made, never a burst of near-equal stamps.
    steps_ms = np.diff(sync["stamp_ns"].to_numpy()) / MS
    assert steps_ms.min() > 8.0, steps_ms.min()
    stalls = len(raw) // STALL_EVERY
    assert (steps_ms > 0.9 * STALL_S * 1e3).sum() >= stalls - 1
    assert result.timing.missed["takktile"] >= 4 * (stalls - 1)
    with TrialReader(result.path) as reader:
        events = [
            dict((kv.key, kv.value) for kv in s.values)
            for _, d in reader.messages(topics.DIAGNOSTICS)
            for s in d.status
            if s.name == "slipkit/recorder/takktile"
        ]
        rig = reader.rig
    gaps = [int(e["count"]) for e in events if e.get("event") == "gap"]
    assert len(gaps) >= stalls - 1 and all(n >= 4 for n in gaps[: stalls - 1]), gaps
    assert rig is not None and rig.takktile_sample_delay_ns == 10 * MS


@pytest.mark.slow
def test_a_sensor_that_hangs_the_firmware_is_device_loss_and_the_trial_stays_valid(
    sim_rig: SimRig, tmp_path: Path
) -> None:
    failed_at: list[int] = []

    def fail(device: SimTakkTileSource) -> None:
        failed_at.append(time.monotonic_ns())
        device.backend.board().fail_sensor(0, 3)

    result, _ = record(sim_rig, tmp_path, "hung", 2.0, fail)
    assert result.complete
    with TrialReader(result.path) as reader:
        assert reader.finished
        statuses = [
            {**dict((kv.key, kv.value) for kv in s.values), "message": s.message}
            for _, d in reader.messages(topics.DIAGNOSTICS)
            for s in d.status
            if s.name == "slipkit/recorder/takktile"
        ]
        sync, robot = reader.frame(topics.SYNC_SAMPLE), reader.frame(topics.ROBOT_STATE)
    lost = [v for v in statuses if v.get("event") == "lost"]
    assert lost and "sent no frame for" in lost[0]["message"], statuses
    assert not any(v.get("event") == "reconnected" for v in statuses)  # a rescan finds it dead
    assert result.timing.reconnects["takktile"] == 0
    assert sync["stamp_ns"].max() < failed_at[0] + 20 * MS  # frames up to the hang ...
    assert robot["sample_ns"].max() > failed_at[0] + 0.8e9  # ... and the robot recorded on


@pytest.mark.slow
def test_the_calibration_record_names_the_coefficient_overflow(sim_rig: SimRig, tmp_path: Path) -> None:
    result, _ = record(sim_rig, tmp_path, "coefficients", 0.3)
    with TrialReader(result.path) as reader:
        calibration = reader.calibration
    assert calibration is not None
    got = {(b.row, b.column): b.coefficients_of for b in calibration.barometers}
    assert got[(0, 5)] == (1, 0) and sum(v is not None for v in got.values()) == 1
    info = slipkit("info", str(result.path), timeout=60)
    assert info.code == 0 and "12 barometers; coefficients: (0, 5) has (1, 0)'s" in info.out


@pytest.mark.slow
def test_rates_the_timer_cannot_make_are_refused_and_slow_ones_record(
    sim_rig: SimRig, tmp_path: Path
) -> None:
    common = ["--robot", sim_rig.robot_url, "--takktile", sim_rig.takktile_url, "--duration", "1"]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    refused = slipkit("record", str(tmp_path / "a"), *common, "--rate-hz", "2", "--trial", "two", timeout=60)
    line = assert_clean_error(refused, "rate_hz 2 is out of reach")
    assert "3.79 to 691 Hz" in line
    assert not any((tmp_path / "a").iterdir())
    slow = slipkit("record", str(tmp_path / "b"), *common, "--rate-hz", "10", "--trial", "ten", timeout=60)
    assert slow.code == 0, slow.err
    sync = read(tmp_path / "b" / "ten.mcap", topics.SYNC_SAMPLE)
    assert 8 <= len(sync) <= 15  # 1 s at 10 Hz, and what the final tick syncs
    assert float(np.median(np.diff(sync["stamp_ns"].to_numpy()))) == pytest.approx(100 * MS, rel=0.02)
