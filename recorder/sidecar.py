"""Side consumers: work that sees every tick's samples beside the recording and can never hold
the loop up (a live slip detector; `detectors.live.LiveDetector` is one).

The recorder knows them only by this protocol. The session hands each tick's `SyncBatch` to the
consumer (`offer`, which must return at once), takes the answers that came back (`drain`, every
50 ms) and gives them to the trial sink, which writes them on `/detector/output` with its next
write batch, on the loop's thread: the trial keeps one writer. A consumer that fails says so
(`failure`) and is left alone from then on; its end is one /diagnostics entry and never the
trial's. A replay passes the same object through `RecorderConfig.detector`, or feeds it by hand
(`offer` each batch, `drain` when it wants the answers).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Protocol

from recorder.sync import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN, DiagnosticEntry, SyncBatch
from schemas.detection import DetectorOutputRows
from schemas.metadata import MetadataRecord

log = logging.getLogger(__name__)

DIAGNOSTIC_NAME = "slipkit/recorder/detector"


class SideConsumer(Protocol):
    """What the session asks of a side consumer."""

    @property
    def failure(self) -> str | None:
        """Why it stopped (None while it works)."""
        ...

    def record(self) -> MetadataRecord:
        """Its metadata record (the `detector` record), written when the trial opens."""
        ...

    def begin(self) -> None:
        """A trial opens: forget the samples of any trial before."""
        ...

    def offer(self, batch: SyncBatch) -> None:
        """The tick's samples; must return at once and never raise."""
        ...

    def drain(self, timeout_s: float = 0.0) -> DetectorOutputRows | None:
        """The answers so far (None: none); with `timeout_s`, wait at most that long for the
        outstanding ones (the trial's end)."""
        ...

    def counters(self) -> Mapping[str, int]:
        """The trial's counts for its diagnostics (offered, answered, dropped, ...)."""
        ...


#: How often the answers are taken (samples' clock): as often as the trial sink writes, since
#: they cannot reach the file sooner (`recorder.trialsink.WRITE_BATCH_NS`); offering is every tick.
DRAIN_EVERY_NS = 50_000_000


class SideFeed:
    """Drives one side consumer for the session: offer every tick, drain every `drain_every_ns`,
    and the diagnostics of its end."""

    def __init__(self, consumer: SideConsumer, *, drain_every_ns: int = DRAIN_EVERY_NS) -> None:
        self.consumer = consumer
        self.drain_every_ns = drain_every_ns
        self._failure: str | None = None  # reported once, when first seen
        self._drained_ns: int | None = None
        self.last_stamp_ns = 0  # the newest sample offered: the log time of what is drained

    def tick(self, batch: SyncBatch) -> tuple[DetectorOutputRows | None, list[DiagnosticEntry]]:
        """Offer the tick's samples and, when due, take the answers that came back."""
        if self._failure is not None:
            return None, []
        self.last_stamp_ns = int(batch.stamp_ns[-1])
        try:
            self.consumer.offer(batch)
            if self._drained_ns is not None and self.last_stamp_ns - self._drained_ns < self.drain_every_ns:
                return None, []
            self._drained_ns = self.last_stamp_ns
            rows = self.consumer.drain()
        except Exception as exc:  # a broken consumer must not end the trial
            log.exception("the side consumer failed; the recording goes on without it")
            return None, self._failed(f"it raised {exc!r}")
        failure = self.consumer.failure
        return rows, (self._failed(failure) if failure is not None else [])

    def finish(self, timeout_s: float) -> tuple[DetectorOutputRows | None, list[DiagnosticEntry]]:
        """The trial's end: its last answers (waiting `timeout_s` at most) and a summary entry."""
        rows = None
        if self._failure is None:
            try:
                rows = self.consumer.drain(timeout_s)
            except Exception as exc:
                log.exception("the side consumer failed at the end of the trial")
                return None, self._failed(f"it raised {exc!r}")
            if self.consumer.failure is not None:
                return rows, self._failed(self.consumer.failure)
        return rows, [self._summary()]

    def _failed(self, reason: str) -> list[DiagnosticEntry]:
        if self._failure is not None:
            return []
        self._failure = reason
        return [self._entry(LEVEL_ERROR, f"the detector stopped: {reason}; the recording went on without it")]

    def _summary(self) -> DiagnosticEntry:
        if self._failure is not None:
            return self._entry(LEVEL_ERROR, f"the detector stopped: {self._failure}")
        counts = self.consumer.counters()
        lost = counts.get("dropped", 0) + counts.get("unanswered", 0)
        level = LEVEL_WARN if lost else LEVEL_OK
        return self._entry(level, f"{counts.get('answered', 0)} windows answered, {lost} not")

    def _entry(self, level: int, message: str) -> DiagnosticEntry:
        try:
            counts = dict(self.consumer.counters())
        except Exception:  # a broken consumer: the message says enough
            counts = {}
        values = (("event", "failed" if level == LEVEL_ERROR else "summary"),)
        return DiagnosticEntry(
            name=DIAGNOSTIC_NAME,
            level=level,
            message=message,
            values=values + tuple((k, str(v)) for k, v in counts.items()),
        )
