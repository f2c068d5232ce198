"""`slipkit replay --view` and `slipkit record --view`: the stream in a live Rerun viewer, through
`viewer.LiveView`.

`ReplayView` is a replay consumer (`recorder.replayfeed`): each tick's `SyncBatch` becomes one
record per sample, offered to the live view. It runs on its consumer thread, never on the loop's:
when the view's queue is full it waits for room (so an as-fast-as-possible replay is shown whole,
at the view's pace), and at a paced rate the feed in front of it drops ticks rather than slow the
loop. `SessionView` feeds one from a recording session's bounded subscriptions on its own thread
(a full subscription drops samples, counted by the session; the loop never waits).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from recorder.session import RecordingSession
from recorder.sync import SyncBatch
from schemas.detection import DetectorOutputRows
from schemas.trial import TrialReader
from viewer.live import LiveView, LiveViewConfig

#: How long a full view queue may stay full before a batch is given up (the view went away).
FULL_TIMEOUT_S = 10.0


@dataclass(frozen=True, slots=True)
class _Robot:
    valid: bool
    tcp_pose: Sequence[float]
    tcp_speed: Sequence[float]
    tcp_force: Sequence[float]


@dataclass(frozen=True, slots=True)
class _Sample:
    """One sync sample as `viewer.live.SyncResultLike`."""

    seq: int
    stamp_ns: int
    pressure_kpa: Sequence[float]
    pressure_zeroed_kpa: Sequence[float]
    pressure_zeroed_counts: Sequence[float]
    robot: _Robot


def batch_samples(batch: SyncBatch) -> list[_Sample]:
    """The batch's rows as records."""
    r = batch.robot

    def rows(a: npt.NDArray[np.float64]) -> list[list[float]]:
        out: list[list[float]] = a.tolist()
        return out

    pose, speed, force = rows(r.tcp_pose), rows(r.tcp_speed), rows(r.tcp_force)
    kpa, zeroed, counts = (
        rows(batch.pressure_kpa),
        rows(batch.pressure_zeroed_kpa),
        rows(batch.pressure_zeroed_counts),
    )
    return [
        _Sample(seq, stamp, kpa[i], zeroed[i], counts[i], _Robot(valid, pose[i], speed[i], force[i]))
        for i, (seq, stamp, valid) in enumerate(
            zip(batch.seq.tolist(), batch.stamp_ns.tolist(), r.valid.tolist(), strict=True)
        )
    ]


class ReplayView:
    """Offers every replayed sample to a `LiveView` (started here, stopped by `close`)."""

    def __init__(self, config: LiveViewConfig) -> None:
        self.view = LiveView(config)
        self.view.start()
        self.given_up = 0  # samples not shown: the view's queue stayed full (it went away)

    @classmethod
    def for_trials(cls, trials: Sequence[Path], *, detector: bool = False, **config: object) -> ReplayView:
        """A view named after the first trial, placed with its rig's sensor mounting."""
        with TrialReader(trials[0]) as reader:
            trial, rig, software = reader.trial, reader.rig, reader.software
        return cls(
            LiveViewConfig(
                trial=trial,
                configuration=software.configuration if software is not None else None,
                sensor_to_tcp=rig.sensor_to_tcp if rig is not None else (0.0,) * 6,
                sink="spawn",
                detector=detector,
                **config,  # type: ignore[arg-type]
            )
        )

    def on_sync_batch(self, batch: SyncBatch) -> None:
        view, size = self.view, self.view.config.queue_size
        samples = batch_samples(batch)
        deadline = time.monotonic() + FULL_TIMEOUT_S
        for sample in samples:
            while view.queued >= size:
                if time.monotonic() > deadline:
                    self.given_up += 1
                    break
                time.sleep(view.config.batch_interval_s / 4)
            else:
                view.offer(sample)

    def on_detector_output(self, rows: DetectorOutputRows) -> None:
        """A live detector's answers, in its lane (config.detector)."""
        if not self.view.offer_detector(rows):
            self.given_up += len(rows)

    def close(self) -> None:
        self.view.stop()


class SessionView:
    """A recording session's samples and its live detector's answers, shown by a `ReplayView`
    from a thread of its own. Make it before `session.start()`; `close` ends it and the view."""

    def __init__(self, session: RecordingSession, view: ReplayView) -> None:
        self.view = view
        self._samples = session.subscribe()
        self._answers = session.subscribe_detector()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="record-view", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                batch = self._samples.get(timeout=0.1)
            except queue.Empty:
                batch = None
            if batch is not None:
                self.view.on_sync_batch(batch)
            while True:
                try:
                    self.view.on_detector_output(self._answers.get_nowait())
                except queue.Empty:
                    break

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.view.close()
