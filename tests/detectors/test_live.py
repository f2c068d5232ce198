"""LiveDetector on a synthetic sample stream: every window answered with what the detector says
of exactly that window; a slow detector drops windows and counts them; a detector that raises,
hangs, returns nonsense or is killed ends the detection, never the caller."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from detectors.errors import DetectorError
from detectors.live import LiveConfig, LiveDetector
from detectors.rule import ConsecutiveRule
from schemas.detection import DetectorOutputRows
from tests.cli import ROOT
from tests.detectors import plugins
from tests.wait import wait_until

rng = np.random.default_rng(16)


@dataclass(frozen=True)
class Batch:
    seq: npt.NDArray[np.int64]
    stamp_ns: npt.NDArray[np.int64]
    pressure_zeroed_counts: npt.NDArray[np.float64]


def stream(n: int, first_seq: int = 0) -> npt.NDArray[np.float64]:
    """n samples of six zeroed counts: a random walk, so windows differ and trends change sign."""
    return np.cumsum(rng.normal(0.0, 3.0, (n, 6)), axis=0) + first_seq


def ticks(counts: npt.NDArray[np.float64], first_seq: int = 0) -> list[Batch]:
    """Ticks of one or two samples, as a live loop emits them; stamps 10 ms apart."""
    out, i = [], 0
    while i < len(counts):
        k = 1 + (i // 7) % 2
        seq = np.arange(first_seq + i, first_seq + min(i + k, len(counts)), dtype=np.int64)
        out.append(Batch(seq, 1_000_000_000 + seq * 10_000_000, counts[i : i + k]))
        i += k
    return out


def run(live: LiveDetector, counts: npt.NDArray[np.float64], first_seq: int = 0) -> DetectorOutputRows:
    parts = []
    for batch in ticks(counts, first_seq):
        live.offer(batch)
        if (rows := live.drain()) is not None:
            parts.append(rows)
    if (rows := live.drain(timeout_s=10.0)) is not None:
        parts.append(rows)
    return DetectorOutputRows.concatenate(parts)


def expected(counts: npt.NDArray[np.float64], ends: npt.NDArray[np.int64]) -> npt.NDArray[np.float32]:
    """What the detector says of the window ending at each sample index (computed here, in-process)."""
    w = plugins.WINDOW
    windows = np.stack([counts[e - w + 1 : e + 1] for e in ends]).astype(np.float32)
    return plugins.trend_probability(windows)


def test_every_window_is_answered_with_the_detectors_answer_for_it() -> None:
    counts = stream(300)
    with LiveDetector(plugins.TrendDetector(), LiveConfig(max_batch=1000)) as live:
        live.begin()
        rows = run(live, counts, first_seq=5)
        assert live.failure is None
        assert live.counters()["unanswered"] == 0 and live.dropped == 0
    w = plugins.WINDOW
    assert live.offered == 300 - (w - 1)  # the first window ends at the window-th sample
    np.testing.assert_array_equal(rows.sync_seq, np.arange(5 + w - 1, 305))
    np.testing.assert_array_equal(rows.stamp_ns, 1_000_000_000 + rows.sync_seq * 10_000_000)
    np.testing.assert_allclose(rows.probability, expected(counts, rows.sync_seq - 5), rtol=1e-6)
    assert 0 < rows.slip.sum() < len(rows)  # the walk goes both ways
    np.testing.assert_array_equal(rows.slip, ConsecutiveRule().apply(rows.probability))
    assert (rows.inference_ns > 0).all()
    record = live.record()
    assert record.name == "tests.detectors.plugins:TrendDetector" and record.window == w
    assert record.details == {"scale": str(plugins.SCALE)} and record.channels == (0, 1, 2, 3, 4, 5)


def test_a_new_trial_starts_its_windows_afresh() -> None:
    first, second = stream(60), stream(50)
    with LiveDetector(plugins.TrendDetector(), LiveConfig(max_batch=1000)) as live:
        live.begin()
        run(live, first)
        live.begin()
        rows = run(live, second, first_seq=0)
    w = plugins.WINDOW
    assert live.offered == 50 - (w - 1) and live.late == 0
    np.testing.assert_allclose(rows.probability, expected(second, rows.sync_seq), rtol=1e-6)


def test_a_slow_detector_drops_the_older_windows_and_counts_them() -> None:
    counts = stream(150)
    with LiveDetector(plugins.SlowDetector(), LiveConfig(max_batch=3)) as live:
        live.begin()
        rows = []
        for batch in ticks(counts):  # as fast as possible: far faster than 50 ms per predict
            live.offer(batch)
            if (r := live.drain()) is not None:
                rows.append(r)
        if (r := live.drain(timeout_s=10.0)) is not None:
            rows.append(r)
        got = DetectorOutputRows.concatenate(rows)
        assert live.failure is None
    assert live.dropped > 0 and live.answered == len(got)
    assert live.offered == live.answered + live.dropped  # every window accounted for
    np.testing.assert_allclose(got.probability, expected(counts, got.sync_seq), rtol=1e-6)
    assert (np.diff(got.sync_seq) > 0).all()


def feed_until_dead(live: LiveDetector, what: str) -> None:
    counts = stream(5000)
    batches = iter(ticks(counts))

    def dead() -> bool:
        live.offer(next(batches))
        live.drain()
        return live.failure is not None

    wait_until(dead, what=what, poll_s=0.01)


def test_a_detector_that_raises_ends_the_detection_not_the_caller() -> None:
    with LiveDetector(plugins.RaisingDetector()) as live:
        live.begin()
        feed_until_dead(live, "the raise to be reported")
        assert live.failure is not None and "RuntimeError: the model fell over" in live.failure
        live.offer(ticks(stream(3))[0])  # still harmless
        assert live.drain() is None


@pytest.mark.slow
def test_a_hanging_detector_is_ended_and_close_does_not_wait_for_it() -> None:
    live = LiveDetector(plugins.HangingDetector(), LiveConfig(stall_s=0.5, close_timeout_s=0.5)).start()
    live.begin()
    feed_until_dead(live, "the stall to be noticed")
    assert live.failure is not None and "no answer for 0.5 s" in live.failure
    t0 = time.monotonic()
    live.close()
    assert time.monotonic() - t0 < 3.0


def test_a_killed_detector_process_is_reported_as_killed() -> None:
    with LiveDetector(plugins.TrendDetector()) as live:
        live.begin()
        pid = live.pid
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        feed_until_dead(live, "the kill to be noticed")
        assert live.failure is not None and "killed by SIGKILL" in live.failure


@pytest.mark.parametrize(
    ("detector", "message"),
    [
        (plugins.BadShapeDetector(), r"predict returned shape \(2,\) for 1 windows"),
        (plugins.FailingStartDetector(), "FileNotFoundError"),
    ],
)
def test_a_detector_that_cannot_answer_fails_at_start(detector: plugins.TrendDetector, message: str) -> None:
    live = LiveDetector(detector)
    with pytest.raises(DetectorError, match=message):
        live.start()
    assert live.pid is None  # nothing left running


def test_an_unpicklable_detector_is_refused_at_start() -> None:
    detector = plugins.TrendDetector()
    detector.model = lambda: None  # type: ignore[assignment]  # a lambda cannot cross to the child
    with pytest.raises(DetectorError, match="cannot start the detector process"):
        LiveDetector(detector).start()


def test_a_hung_detector_dies_with_its_parent() -> None:
    parent = subprocess.Popen(
        [sys.executable, "-m", "tests.detectors.hang_parent"], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    child = None
    try:
        assert parent.stdout is not None
        line = parent.stdout.readline()
        assert line.startswith("PID "), line
        child = int(line.split()[1])
        assert _running(child)
        parent.kill()
        parent.wait(timeout=10)
        wait_until(lambda: not _running(child), what="the hung detector to die with its parent")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        if child is not None and _running(child):  # the test failed: leave no orphan behind
            os.kill(child, signal.SIGKILL)


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")
