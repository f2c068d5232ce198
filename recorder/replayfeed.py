"""ConsumerFeed: hands the loop's output to one replay consumer on its own thread.

A consumer (a detector, a viewer, a test's collector) is any object with some of the
`recorder.sync.SyncSink` callbacks (`on_sync_batch` at least, in practice) and optionally
`on_trial_start(path)` / `on_trial_end(path)` and `on_detector_output(rows)` (a live detector's
answers, `schemas.detection.DetectorOutputRows`, when the replay runs one). The feed is the
`SyncSink` the loop calls: every call becomes an item on a bounded queue that the feed's thread
hands to the consumer in order, so the loop never runs consumer code.

* A consumer that raises is logged (the first time with its traceback) and counted; it keeps
  receiving the calls that follow, and the replay goes on.
* `block=False` (a paced replay): a full queue drops the call and counts it, so a slow consumer
  never slows the loop. `block=True` (as fast as possible): the loop waits for room, so the
  replay runs at the pace of its slowest consumer and every consumer sees every call; one that
  gives no room for `stall_timeout_s` is declared stalled and is fed nothing more.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, cast

from recorder.fanout import callbacks_of
from recorder.handlers import Stamped
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.sync import DiagnosticEntry, SyncBatch
from recorder.wrench import WrenchSample
from schemas.detection import DetectorOutputRows

log = logging.getLogger(__name__)

_END = object()
Call = tuple[Callable[..., object], tuple[Any, ...]]
_TRIAL_HOOKS = ("on_trial_start", "on_trial_end")


class ReplayConsumer(Protocol):
    """The least a consumer is: it takes each tick's sync samples (other callbacks optional)."""

    def on_sync_batch(self, batch: SyncBatch) -> None: ...


class ConsumerFeed:
    """One consumer behind a bounded queue and a thread (a `SyncSink`; see the module docstring)."""

    def __init__(
        self, consumer: object, *, block: bool, maxsize: int = 256, stall_timeout_s: float = 30.0
    ) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.consumer = consumer
        self.name = type(consumer).__name__
        self.block = block
        self.stall_timeout_s = stall_timeout_s
        self._calls = callbacks_of(consumer)
        for hook in _TRIAL_HOOKS:
            if callable(fn := getattr(consumer, hook, None)):
                self._calls[hook] = fn
        self._queue: queue.Queue[Call | object] = queue.Queue(maxsize=maxsize)
        self._thread = threading.Thread(target=self._run, name=f"replay-consumer-{self.name}", daemon=True)
        self.errors = 0  # calls that raised
        self.dropped_calls = 0  # never handed over (queue full, or the consumer stalled)
        self.dropped_samples = 0  # sync samples among them
        self.stalled = False
        self._thread.start()

    # -- the loop's side -------------------------------------------------------------------
    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
        self._put("on_robots", (samples,))

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        self._put("on_frames", (frames, compensated))

    def on_sync_batch(self, batch: SyncBatch) -> None:
        self._put("on_sync_batch", (batch,), samples=len(batch))

    def on_diagnostics(self, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None:
        self._put("on_diagnostics", (stamp_ns, entries))

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
        self._put("on_wrenches", (samples,))

    def on_detector_output(self, rows: DetectorOutputRows) -> None:
        self._put("on_detector_output", (rows,))

    def trial_start(self, path: Path) -> None:
        self._put("on_trial_start", (path,))

    def trial_end(self, path: Path) -> None:
        self._put("on_trial_end", (path,))

    def _put(self, name: str, args: tuple[Any, ...], *, samples: int = 0) -> None:
        fn = self._calls.get(name)
        if fn is None:
            return
        if not self._offer((fn, args)):
            self.dropped_calls += 1
            self.dropped_samples += samples

    def _offer(self, item: object) -> bool:
        if self.stalled:
            return False
        try:
            if self.block:
                self._queue.put(item, timeout=self.stall_timeout_s)
            else:
                self._queue.put_nowait(item)
        except queue.Full:
            if self.block:
                self.stalled = True
                log.error(
                    "replay consumer %s took nothing for %g s: it is fed no more",
                    self.name,
                    self.stall_timeout_s,
                )
            return False
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Let the consumer finish what is queued (at most `timeout_s`), then end the thread."""
        with contextlib.suppress(queue.Full):  # a stalled consumer: the join below gives up too
            self._queue.put(_END, timeout=timeout_s)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self.stalled = True
            log.error("replay consumer %s did not finish within %g s; left behind", self.name, timeout_s)
        if self.errors:
            log.warning("replay consumer %s raised %d time(s)", self.name, self.errors)

    # -- the consumer's thread -------------------------------------------------------------
    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _END:
                return
            fn, args = cast(Call, item)
            self._call(fn, args)

    def _call(self, fn: Callable[..., object], args: tuple[Any, ...]) -> None:
        try:
            fn(*args)
        except Exception:
            self.errors += 1
            if self.errors == 1:
                log.exception(
                    "replay consumer %s raised (the replay goes on; counting further errors)", self.name
                )
