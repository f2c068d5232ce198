"""FanoutSink: one `recorder.sync.SyncSink` that hands every callback to several sinks in turn.

The session's loop writes the trial file through `recorder.trialsink.TrialSink` and also feeds
whatever else listens (its live subscribers, a replay's consumers). A listener needs only the
callbacks it wants: a sink without `on_frames`, say, is simply not called for frames. The
listeners run on the loop's thread, in the order given, so they must not block (a slow one is
put behind a queue: `recorder.replayfeed.ConsumerFeed`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from recorder.handlers import Stamped
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.sync import DiagnosticEntry, SyncBatch
from recorder.wrench import WrenchSample
from schemas.detection import DetectorOutputRows

#: The callbacks of `recorder.sync.SyncSink`, and a live detector's answers (the session's own,
#: `recorder.session`; a listener without a detector never gets it).
CALLBACKS = (
    "on_robots",
    "on_frames",
    "on_sync_batch",
    "on_diagnostics",
    "on_wrenches",
    "end_tick",
    "on_detector_output",
)


def callbacks_of(sink: object) -> dict[str, Callable[..., Any]]:
    """The `SyncSink` callbacks `sink` defines, by name."""
    return {name: fn for name in CALLBACKS if callable(fn := getattr(sink, name, None))}


class FanoutSink:
    """Calls each of `sinks` (in order) with every callback it defines."""

    def __init__(self, sinks: Sequence[object]) -> None:
        found = [callbacks_of(sink) for sink in sinks]
        self._calls = {name: tuple(c[name] for c in found if name in c) for name in CALLBACKS}

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
        for fn in self._calls["on_robots"]:
            fn(samples)

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        for fn in self._calls["on_frames"]:
            fn(frames, compensated)

    def on_sync_batch(self, batch: SyncBatch) -> None:
        for fn in self._calls["on_sync_batch"]:
            fn(batch)

    def on_diagnostics(self, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None:
        for fn in self._calls["on_diagnostics"]:
            fn(stamp_ns, entries)

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
        for fn in self._calls["on_wrenches"]:
            fn(samples)

    def end_tick(self, now_ns: int, *, final: bool = False) -> None:
        for fn in self._calls["end_tick"]:
            fn(now_ns, final=final)

    def on_detector_output(self, rows: DetectorOutputRows) -> None:
        for fn in self._calls["on_detector_output"]:
            fn(rows)


class BatchCallback:
    """A sink with only `on_sync_batch`: a plain function as a `FanoutSink` listener."""

    def __init__(self, fn: Callable[[SyncBatch], None]) -> None:
        self.on_sync_batch = fn
