"""recorder.replay: a recorded trial played back through the recorder's own loop, to consumers.

Ground truth is the trial file itself: the /sync/sample rows its live loop wrote.
"""

from __future__ import annotations

import logging
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from recorder.clock import PacedClock
from recorder.errors import RecorderConfigError, ReplayError
from recorder.replay import replay_trials
from recorder.sync import SyncBatch
from schemas import topics
from schemas.detection import DetectorOutputRows
from schemas.errors import TrialError
from schemas.trial import TrialReader
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.conftest import SimRigPool
from tests.replaytrials import Collector, record_moving_trial, recorded_sync


@pytest.fixture
def trial(moving_trial: Path) -> Path:
    return moving_trial


def duration_s(path: Path) -> float:
    stamps = recorded_sync(path)["stamp_ns"]
    return (int(stamps[-1]) - int(stamps[0])) / 1e9


def test_as_fast_as_possible_gives_the_recorded_sync_samples(trial: Path) -> None:
    recorded = recorded_sync(trial)
    before = sorted(trial.parent.iterdir())
    collector = Collector()
    stats = replay_trials([trial], rate=None, consumers=[collector])
    replayed = collector.frame(recorded)
    assert replayed.height == recorded.height > 150
    assert replayed.equals(recorded)
    assert recorded["tcp_speed_0"].max() > 0.03  # the arm moved: robot states were interpolated
    with TrialReader(trial) as reader:
        counts = reader.message_counts()
    assert collector.robots == counts[topics.ROBOT_STATE]  # the other callbacks, when defined
    assert collector.frames == counts[topics.TAKKTILE_RAW]
    assert collector.trials == [("start", trial), ("end", trial)]
    assert stats.samples == recorded.height and len(stats.trials) == 1
    assert stats.trials[0].written is None and sorted(trial.parent.iterdir()) == before  # nothing written
    assert stats.virtual_s == pytest.approx(duration_s(trial), abs=0.05)
    assert stats.tick_error_p99_ms is None and stats.consumer_errors == 0 and stats.dropped_samples == 0


@pytest.mark.slow
def test_real_pace_takes_the_trials_time_and_gives_the_same_samples(trial: Path) -> None:
    recorded = recorded_sync(trial)
    collector = Collector()
    started = time.monotonic()
    stats = replay_trials([trial], rate=1.0, consumers=[collector])
    elapsed = time.monotonic() - started
    assert 0.8 * duration_s(trial) < elapsed < 3 * duration_s(trial) + 1.0
    assert collector.frame(recorded).equals(recorded)
    sizes = [len(b) for b in collector.batches]
    assert np.median(sizes) == 1  # as live: a tick drains the frame or two that arrived since the last
    assert stats.tick_error_p50_ms is not None and stats.tick_error_p99_ms is not None
    assert stats.pace == pytest.approx(1.0, rel=0.7)


@pytest.fixture(scope="module")
def ft300_trial(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Path:
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    return record_moving_trial(rig, tmp_path_factory.mktemp("ft300"), "ft300", ft300=True)


@pytest.mark.slow
def test_a_trial_with_the_ft300_as_force_source_replays_its_wrench(ft300_trial: Path) -> None:
    """/ft/wrench is replayed too: the same rows, but for the robot samples ahead of the first
    recorded reading (they were interpolated from the tare's readings, which are not recorded).

    (Nor can a replay promise the live loop's decision for a frame that gave up waiting for its
    robot bracket: there, the robot samples waited for the FT300's readings, which a loaded
    machine delivers late; such frames are held, `robot_skew_ns` > 0, in the recording.)
    """
    recorded = recorded_sync(ft300_trial)
    collector = Collector()
    replay_trials([ft300_trial], rate=None, consumers=[collector])
    ours, theirs = collector.frame(recorded).to_numpy(), recorded.to_numpy()
    differs = ~((ours == theirs) | (np.isnan(ours) & np.isnan(theirs))).all(axis=1)
    first = int(np.argmin(differs))  # the rows ahead of the first wrench: a prefix, with no force
    forces = [recorded.columns.index(f"tcp_force_{i}") for i in range(6)]
    assert differs[:first].all() and np.isnan(ours[:first][:, forces]).all()
    interpolated = (recorded["robot_skew_ns"] == 0).to_numpy()
    assert not (differs & interpolated)[first:].any() and interpolated.mean() > 0.9
    with TrialReader(ft300_trial) as reader:
        first_reading_ns = int(reader.frame(topics.FT_WRENCH)["receive_ns"][0])
        robot_ns = reader.frame(topics.ROBOT_STATE)["sample_ns"].to_numpy()
    # a row is interpolated from the robot sample at or before it: the first with a wrench is
    # the first at or after the first reading
    first_with_wrench_ns = int(robot_ns[robot_ns >= first_reading_ns][0])
    assert first == 0 or int(recorded["stamp_ns"][first - 1]) < first_with_wrench_ns
    assert recorded["tcp_force_2"].abs().max() > 0.0  # the FT300's, not a constant


class Failing:
    """Raises on every third batch."""

    def __init__(self) -> None:
        self.calls = 0

    def on_sync_batch(self, batch: SyncBatch) -> None:
        self.calls += 1
        if self.calls % 3 == 0:
            raise RuntimeError("a broken detector")


def test_a_raising_consumer_is_counted_and_logged_and_the_others_get_everything(
    trial: Path, caplog: pytest.LogCaptureFixture
) -> None:
    failing, collector = Failing(), Collector()
    with caplog.at_level(logging.WARNING, logger="recorder.replayfeed"):
        stats = replay_trials([trial], rate=None, consumers=[failing, collector])
    assert failing.calls == len(collector.batches) > 0  # it kept being called after raising
    assert stats.consumer_errors == failing.calls // 3 > 0
    assert "a broken detector" in caplog.text and f"raised {stats.consumer_errors} time(s)" in caplog.text
    assert stats.samples == recorded_sync(trial).height == sum(len(b) for b in collector.batches)


class Slow:
    """Takes 30 ms per batch: far slower than the loop (200 ticks a second at rate 2)."""

    def __init__(self) -> None:
        self.samples = 0

    def on_sync_batch(self, batch: SyncBatch) -> None:
        time.sleep(0.03)
        self.samples += len(batch)


@pytest.mark.slow
def test_a_slow_consumer_loses_ticks_at_real_pace_and_never_slows_the_loop(trial: Path) -> None:
    slow, collector = Slow(), Collector()
    stats = replay_trials([trial], rate=2.0, consumers=[slow, collector], queue_size=4)
    lost_slow, lost_fast = (c.dropped_samples for c in stats.consumers)
    assert lost_slow > stats.samples / 2  # it could take ~33 batches a second of 200
    assert slow.samples + lost_slow == stats.samples  # what it missed is counted, nothing twice
    assert sum(len(b) for b in collector.batches) + lost_fast == stats.samples
    assert stats.trials[0].wall_s < 3 * duration_s(trial) / 2 + 1.0


def test_several_trials_play_in_order_and_out_dir_gets_the_resynchronised_files(
    trial: Path, tmp_path: Path
) -> None:
    second = tmp_path / "second.mcap"
    shutil.copyfile(trial, second)
    out = tmp_path / "out"
    out.mkdir()
    collector = Collector()
    stats = replay_trials([trial, second], rate=None, consumers=[collector], out_dir=out)
    assert [kind for kind, _ in collector.trials] == ["start", "end"] * 2
    assert [p for kind, p in collector.trials if kind == "start"] == [trial, second]
    recorded = recorded_sync(trial)
    assert stats.samples == 2 * recorded.height
    assert [t.written for t in stats.trials] == [out / "moving.mcap", out / "second.mcap"]
    for written in (out / "moving.mcap", out / "second.mcap"):
        assert recorded_sync(written).equals(recorded)
    with pytest.raises(ReplayError, match="exists"):
        replay_trials([trial], rate=None, out_dir=out)


def test_stop_ends_the_replay_early_with_what_was_delivered(trial: Path) -> None:
    stop = threading.Event()
    collector = Collector()

    def progress(_: object) -> None:
        if len(collector.batches) >= 20:
            stop.set()

    stats = replay_trials([trial, trial], rate=4.0, consumers=[collector], progress=progress, stop=stop)
    assert stats.stopped and len(stats.trials) == 1
    recorded = recorded_sync(trial)
    assert 0 < stats.samples < recorded.height
    # the last tick synced the frames still waiting for their robot bracket without it
    settled = stats.samples - len(collector.batches[-1])
    assert collector.frame(recorded).head(settled).equals(recorded.head(settled))


def test_what_cannot_be_replayed_is_refused_before_anything_plays(trial: Path, tmp_path: Path) -> None:
    collector = Collector()
    partial = tmp_path / "cut.mcap.partial"
    shutil.copyfile(trial, partial)
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(trial.read_bytes()[: trial.stat().st_size // 2])
    synthetic = write_synthetic_trial(
        tmp_path / "synthetic.mcap", SyntheticTrial(duration_s=1, raw_streams=True)
    )
    cases: list[tuple[Path, type[Exception], str]] = [
        (tmp_path / "missing.mcap", TrialError, "no such file"),
        (partial, ReplayError, "slipkit recover"),
        (torn, ReplayError, "not a finished trial"),
        (synthetic, ReplayError, "no /robot/state"),
    ]
    for bad, error, match in cases:
        with pytest.raises(error, match=match):
            replay_trials([trial, bad], rate=None, consumers=[collector])
    assert collector.batches == []  # the good trial ahead of the bad one never played
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(RecorderConfigError, match="rate"):
            replay_trials([trial], rate=rate)


def test_the_paced_clock_wakes_at_its_deadlines_and_delivers_what_has_arrived() -> None:
    clock = PacedClock(50.0)  # 10 ms of recorded time per 0.2 ms
    clock.advance_to(1_000_000_000)
    delivered: list[int] = []
    clock.add_listener(delivered.append)
    deadlines = [1_000_000_000 + k * 10_000_000 for k in range(1, 21)]
    started = time.monotonic()
    for deadline in deadlines:
        clock.sleep_until(deadline)
        assert clock.now_ns() >= deadline
    elapsed = time.monotonic() - started
    assert all(d >= deadline for d, deadline in zip(delivered, deadlines, strict=True))
    assert elapsed >= 0.200 / 50 * 0.99  # 200 ms of recorded time at 50x
    assert len(clock.wakes_ns) == 20
    assert pl.Series(np.diff(clock.wakes_ns)).min() > 0


@pytest.mark.slow
def test_a_live_detector_runs_beside_the_replayed_loop_and_its_answers_are_written(
    trial: Path, tmp_path: Path
) -> None:
    """`detector=`: the recorder's live-detector seam (`RecorderConfig.detector`) in each trial's
    replay session; at a paced rate it keeps up, and its answers are the detector's on the
    replayed windows."""
    from detectors.live import LiveDetector
    from tests.detectors import plugins

    class Answers:  # a consumer that also takes the detector's answers
        def __init__(self) -> None:
            self.seqs: list[int] = []

        def on_sync_batch(self, batch: object) -> None:
            pass

        def on_detector_output(self, rows: DetectorOutputRows) -> None:
            self.seqs.extend(rows.sync_seq.tolist())

    answers = Answers()
    with LiveDetector(plugins.TrendDetector()) as live:
        stats = replay_trials([trial], rate=2.0, out_dir=tmp_path, detector=live, consumers=[answers])
    written = stats.trials[0].written
    assert written is not None
    with TrialReader(written) as reader:
        sync = reader.frame(topics.SYNC_SAMPLE).sort("seq")
        out = reader.frame(topics.DETECTOR_OUTPUT)
        assert reader.record(type(live.record())) == live.record()
    assert len(out) > 0.5 * (len(sync) - plugins.WINDOW)  # most windows answered at twice real time
    seqs = out["sync_seq"].to_numpy().astype(np.int64)
    counts = np.stack([sync[f"pressure_zeroed_counts_{i}"].to_numpy() for i in range(6)], axis=1)
    windows = np.stack([counts[s - plugins.WINDOW + 1 : s + 1] for s in seqs]).astype(np.float32)
    np.testing.assert_allclose(out["probability"].to_numpy(), plugins.trend_probability(windows), rtol=1e-6)
    assert answers.seqs == seqs.tolist()  # the consumer got every answer the trial holds
