"""`slipkit replay` as a user runs it: the summary, -o files, --view's consumer, clean errors."""

from __future__ import annotations

import re
import shutil
import signal
from pathlib import Path

import pytest

from recorder.replay import replay_trials
from schemas import topics
from schemas.trial import TrialReader
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from slipkit.replayview import ReplayView
from tests.cli import assert_clean_error, slipkit, slipkit_popen
from tests.partial import flushed
from tests.replaytrials import recorded_sync
from tests.wait import wait_until
from viewer.live import LiveViewConfig


def summary_samples(out: str) -> int:
    found = re.search(r"replayed 1 trial: (\d+) samples", out)
    assert found, out
    return int(found.group(1))


def test_replay_as_fast_as_possible_writes_the_resynchronised_trial(
    moving_trial: Path, tmp_path: Path
) -> None:
    out = tmp_path / "again"  # created, like every output directory
    result = slipkit("replay", str(moving_trial), "--rate", "max", "-o", str(out))
    assert result.code == 0, result
    recorded = recorded_sync(moving_trial)
    assert summary_samples(result.out) == recorded.height
    assert f"wrote {out / 'moving.mcap'}" in result.out
    assert "tick interval error" not in result.out  # only a paced replay keeps time
    assert recorded_sync(out / "moving.mcap").equals(recorded)


@pytest.mark.slow
def test_replay_at_real_pace_reports_its_tick_interval_error(moving_trial: Path, tmp_path: Path) -> None:
    result = slipkit("replay", str(moving_trial), cwd=tmp_path)
    assert result.code == 0, result
    assert summary_samples(result.out) == recorded_sync(moving_trial).height
    assert re.search(r"tick interval error p50 [\d.]+ ms, p99 [\d.]+ ms", result.out), result
    assert list(tmp_path.iterdir()) == []  # nothing written without -o


@pytest.mark.slow  # one process per case
def test_bad_input_is_one_clean_error(moving_trial: Path, tmp_path: Path) -> None:
    partial = tmp_path / "cut.mcap.partial"
    shutil.copyfile(moving_trial, partial)
    synthetic = write_synthetic_trial(
        tmp_path / "synthetic.mcap", SyntheticTrial(duration_s=1, raw_streams=True)
    )
    taken = tmp_path / "taken"
    taken.mkdir()
    shutil.copyfile(moving_trial, taken / "moving.mcap")
    cases = [
        (("replay", str(tmp_path / "missing.mcap")), "no such file"),
        (("replay", str(partial)), "slipkit recover"),
        (("replay", str(synthetic)), "no /robot/state"),
        (("replay", str(moving_trial), "--rate", "0"), "--rate must be a number > 0"),
        (("replay", str(moving_trial), "--rate", "fast"), "or max"),
        (("replay", str(moving_trial), "--rate", "max", "-o", str(taken)), "exists"),
    ]
    for args, match in cases:
        assert_clean_error(slipkit(*args), match)
    assert (taken / "moving.mcap").read_bytes() == moving_trial.read_bytes()  # never overwritten


def test_the_view_consumer_offers_every_replayed_sample(moving_trial: Path, tmp_path: Path) -> None:
    """--view's consumer, saving to an .rrd instead of a viewer window: an as-fast-as-possible
    replay is shown whole (the consumer waits for the view rather than lose samples)."""
    rrd = tmp_path / "live.rrd"
    view = ReplayView(LiveViewConfig(sink="save", save_path=rrd, queue_size=50))
    try:
        stats = replay_trials([moving_trial], rate=None, consumers=[view])
    finally:
        view.close()
    assert view.view.sent == stats.samples == recorded_sync(moving_trial).height
    assert view.view.dropped == 0 and view.given_up == 0
    assert rrd.stat().st_size > 0


@pytest.mark.slow
def test_ctrl_c_stops_a_replay_and_finishes_its_file(moving_trial: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = slipkit_popen("replay", str(moving_trial), "--rate", "0.5", "-o", str(out))
    try:
        partial = out / "moving.mcap.partial"
        scratch = tmp_path / "scratch.mcap"
        wait_until(lambda: flushed(partial, scratch) > 0, what="the replay to write its first samples")
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    stopped = re.search(r"replayed 1 trial \(stopped early\): (\d+) samples", stdout)
    assert stopped, stdout
    written = recorded_sync(out / "moving.mcap")  # finished, not left partial
    assert written.height == int(stopped.group(1)) < recorded_sync(moving_trial).height


@pytest.mark.slow
def test_replay_with_a_detector_writes_its_answers_and_says_what_it_did(
    moving_trial: Path, tmp_path: Path
) -> None:
    out = tmp_path / "again"
    spec = "tests.detectors.plugins:TrendDetector"
    result = slipkit("replay", str(moving_trial), "--rate", "4", "--detector", spec, "-o", str(out))
    assert result.code == 0, result
    assert re.search(r"detector: \d+ of \d+ windows answered", result.out), result
    with TrialReader(out / "moving.mcap") as reader:
        assert len(reader.frame(topics.DETECTOR_OUTPUT)) > 0
        assert reader.detector is not None


def test_replay_with_a_detector_that_does_not_import_is_one_error(moving_trial: Path) -> None:
    result = slipkit("replay", str(moving_trial), "--detector", "no_such_module:Thing")
    assert_clean_error(result, "no_such_module")
