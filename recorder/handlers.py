"""One handler per device: a reader thread that buffers stamped samples and counts what went wrong.

The reader thread reads, numbers each sample (`seq` from 0) and pushes it into a bounded buffer
under a lock; the recording loop `drain()`s it every tick, the force regulation asks `latest()`.
A lost device never stops the trial: the handler records the loss, retries `reconnect()` with
back-off until the device returns, and the gap shows in the counters and in its events (which
the session writes to `/diagnostics`). A replayed source is `pump()`ed synchronously instead of
running a thread (see `recorder.sources`).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

from recorder.clock import Clock, MonotonicClock
from recorder.sources import ReplaySource, Source, Timestamped

log = logging.getLogger(__name__)

T = TypeVar("T", bound=Timestamped)

EventKind = Literal["gap", "lost", "reconnected", "overflow", "failed"]

#: `detector(previous, current)` → how many samples were lost between the two (0 when none).
GapDetector = Callable[[T, T], int]


@dataclass(frozen=True, slots=True)
class Stamped(Generic[T]):
    """A sample with its host sequence number (from 0, per stream) and host receive time."""

    seq: int
    receive_ns: int
    value: T


@dataclass(frozen=True, slots=True, kw_only=True)
class StreamEvent:
    """Something worth a line in `/diagnostics`: a gap, a loss, a reconnect, an overflow."""

    stream: str
    kind: EventKind
    stamp_ns: int  # host monotonic time of the event
    count: int  # samples missed (gap), dropped (overflow), ns without the device (reconnected)
    message: str


@dataclass(frozen=True, slots=True, kw_only=True)
class StreamStats:
    """A snapshot of one handler's counters."""

    name: str
    received: int
    dropped: int  # pushed out of a full buffer before the loop drained them
    missed: int  # lost before reaching the host (from the gap detector)
    gaps: int  # gap events
    losses: int  # times the device was lost
    reconnects: int  # times it came back
    connected: bool
    last_receive_ns: int | None


@dataclass(frozen=True, kw_only=True)
class HandlerConfig:
    """Buffering and retry policy of a handler."""

    capacity: int = 16384  # samples; 32 s of 500 Hz robot data
    read_timeout_ms: int = 100  # bounds how long stop() waits for the reader
    reconnect_initial_s: float = 0.05
    reconnect_max_s: float = 1.0

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {self.capacity}")
        if self.read_timeout_ms < 1:
            raise ValueError(f"read_timeout_ms must be >= 1, got {self.read_timeout_ms}")
        if not 0 < self.reconnect_initial_s <= self.reconnect_max_s:
            raise ValueError("reconnect back-off must satisfy 0 < initial <= max")


class StreamHandler(Generic[T]):
    """Reads one source on its own thread (or by `pump`), buffers and counts its samples."""

    def __init__(
        self,
        source: Source[T],
        *,
        config: HandlerConfig | None = None,
        clock: Clock | None = None,
        gap_detector: GapDetector[T] | None = None,
    ) -> None:
        self.source = source
        # isinstance on a runtime Protocol costs ~30 µs: decide once, not per pump.
        self._replay: ReplaySource[T] | None = source if isinstance(source, ReplaySource) else None
        self.config = config or HandlerConfig()
        self._clock: Clock = clock or MonotonicClock()
        self._gap_detector = gap_detector
        self._lock = threading.Lock()
        self._buffer: deque[Stamped[T]] = deque()
        self._events: list[StreamEvent] = []
        self._latest: Stamped[T] | None = None
        self._seq = 0
        self._dropped = self._missed = self._gaps = self._losses = self._reconnects = 0
        self._connected = True
        self._lost_at_ns = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._skip_before_ns: int | None = None
        self.skipped = 0  # samples from before `start(skip_before_ns=...)`, dropped unnumbered
        self.failure: BaseException | None = None

    @property
    def name(self) -> str:
        return self.source.name

    # -- running ---------------------------------------------------------------------------
    def start(self, *, skip_before_ns: int | None = None) -> None:
        """Start the reader thread (the source must be connected); samples taken before
        `skip_before_ns` (sample time where they have one) are dropped before numbering."""
        if self._thread is not None:
            raise RuntimeError(f"{self.name} handler already started")
        self._skip_before_ns = skip_before_ns
        self._thread = threading.Thread(target=self._run, name=f"read-{self.name}", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the reader thread and wait for it (the caller closes the source)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.warning("%s reader did not stop within %.1f s", self.name, timeout_s)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def pump(self, until_ns: int) -> int:
        """Replay: read every sample received at or before `until_ns`; how many were read."""
        source = self._replay
        if source is None:
            raise TypeError(f"{self.name}: only a ReplaySource can be pumped")
        samples = source.read_until(until_ns)
        with self._lock:
            for sample in samples:
                self._accept_locked(sample)
        return len(samples)

    @property
    def exhausted(self) -> bool:
        """Replay: nothing left to pump."""
        return self._replay is not None and self._replay.peek_receive_ns() is None

    def _run(self) -> None:
        backoff = self.config.reconnect_initial_s
        while not self._stop.is_set():
            if not self._connected:
                if self._try_reconnect():
                    backoff = self.config.reconnect_initial_s
                else:
                    self._stop.wait(backoff)
                    backoff = min(2 * backoff, self.config.reconnect_max_s)
                continue
            try:
                sample = self.source.read(self.config.read_timeout_ms)
            except OSError as exc:  # ConnectionError, TimeoutError and USB errors alike
                self._lose(exc)
                continue
            except Exception as exc:
                self._fail(exc)
                return
            if sample is not None:
                self._accept(sample)

    def _try_reconnect(self) -> bool:
        try:
            self.source.reconnect()
        except OSError as exc:
            log.debug("%s still unavailable: %s", self.name, exc)
            return False
        except Exception as exc:
            self._fail(exc)
            self._stop.set()
            return False
        now = self._clock.now_ns()
        with self._lock:
            self._connected = True
            self._reconnects += 1
            outage = now - self._lost_at_ns
            self._events.append(
                StreamEvent(
                    stream=self.name,
                    kind="reconnected",
                    stamp_ns=now,
                    count=outage,
                    message=f"{self.name} reconnected after {outage / 1e9:.3f} s",
                )
            )
        log.warning("%s reconnected after %.3f s", self.name, outage / 1e9)
        return True

    def _lose(self, exc: BaseException) -> None:
        with self._lock:
            self._losses += 1
            self._lost_at_ns = self._stopped("lost", f"{self.name} lost: {exc}")
        log.warning("%s lost: %s", self.name, exc)

    def _fail(self, exc: BaseException) -> None:
        self.failure = exc
        with self._lock:
            self._stopped("failed", f"{self.name} reader stopped: {type(exc).__name__}: {exc}")
        log.error("%s reader stopped: %r", self.name, exc)

    def _stopped(self, kind: EventKind, message: str) -> int:
        """Mark the stream down and record why (the lock held); returns the time it happened."""
        now = self._clock.now_ns()
        self._connected = False
        self._events.append(StreamEvent(stream=self.name, kind=kind, stamp_ns=now, count=0, message=message))
        return now

    def _accept(self, sample: T) -> None:
        with self._lock:
            self._accept_locked(sample)

    def _accept_locked(self, sample: T) -> None:
        if self._skip_before_ns is not None:
            if _sample_ns(sample) < self._skip_before_ns:
                self.skipped += 1
                return
            self._skip_before_ns = None
        item = Stamped(self._seq, sample.receive_ns, sample)
        self._seq += 1
        previous = self._latest
        if previous is not None and self._gap_detector is not None:
            missed = self._gap_detector(previous.value, sample)
            if missed > 0:
                self._missed += missed
                self._gaps += 1
                self._events.append(
                    StreamEvent(
                        stream=self.name,
                        kind="gap",
                        stamp_ns=sample.receive_ns,
                        count=missed,
                        message=f"{self.name}: {missed} sample(s) missing before {item.seq}",
                    )
                )
        if len(self._buffer) >= self.config.capacity:
            self._buffer.popleft()
            self._dropped += 1
            if self._dropped == 1 or self._dropped % 1000 == 0:
                self._events.append(
                    StreamEvent(
                        stream=self.name,
                        kind="overflow",
                        stamp_ns=sample.receive_ns,
                        count=self._dropped,
                        message=f"{self.name}: buffer full, {self._dropped} dropped so far",
                    )
                )
        self._buffer.append(item)
        self._latest = item

    def begin_anew(self) -> None:
        """Forget what was read so far (a device opened before its trial, e.g. for the wrist
        sensor's tare): buffer, events and counters start from zero; `latest()` keeps the newest."""
        with self._lock:
            self._buffer.clear()
            self._events.clear()
            self._seq = 0
            self._dropped = self._missed = self._gaps = self._losses = self._reconnects = 0

    # -- consuming -------------------------------------------------------------------------
    def drain(self) -> list[Stamped[T]]:
        """Every buffered sample, oldest first, emptying the buffer."""
        with self._lock:
            items = list(self._buffer)
            self._buffer.clear()
        return items

    def latest(self, max_age_ns: int | None = None) -> Stamped[T] | None:
        """The newest sample (drained or not); None if none is younger than `max_age_ns`."""
        with self._lock:
            item = self._latest
        if item is None:
            return None
        if max_age_ns is not None and self._clock.now_ns() - item.receive_ns > max_age_ns:
            return None
        return item

    def take_events(self) -> list[StreamEvent]:
        """The events since the last call."""
        with self._lock:
            events, self._events = self._events, []
        return events

    @property
    def connected(self) -> bool:
        with self._lock:
            return self._connected

    def stats(self) -> StreamStats:
        with self._lock:
            return StreamStats(
                name=self.name,
                received=self._seq,
                dropped=self._dropped,
                missed=self._missed,
                gaps=self._gaps,
                losses=self._losses,
                reconnects=self._reconnects,
                connected=self._connected,
                last_receive_ns=None if self._latest is None else self._latest.receive_ns,
            )


class IntervalGapDetector:
    """Counts samples missing from a nominally periodic stream with no counter (TakkTile frames).

    The interval is between sample times where the samples have them (a TakkTile frame's
    `sample_ns`), else between receive times. An interval longer than `tolerance` periods means
    round(interval / period) − 1 lost samples: the board made no frame while the host was not
    reading (it holds one), so a late read is a gap, not a burst.
    """

    def __init__(self, period_ns: int, tolerance: float = 1.5) -> None:
        if period_ns <= 0 or tolerance <= 1.0:
            raise ValueError("period_ns must be > 0 and tolerance > 1")
        self.period_ns = period_ns
        self.tolerance = tolerance

    def __call__(self, previous: Timestamped, current: Timestamped) -> int:
        interval = _sample_ns(current) - _sample_ns(previous)
        if interval <= self.tolerance * self.period_ns:
            return 0
        return max(0, round(interval / self.period_ns) - 1)


def _sample_ns(sample: Timestamped) -> int:
    return int(getattr(sample, "sample_ns", sample.receive_ns))
