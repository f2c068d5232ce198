"""Live detection: any `Detector` beside a recording, in a child process it can never stall.

    with LiveDetector(detector) as live:       # starts the child, waits until it is ready
        config = RecorderConfig(..., detector=live)   # the recorder feeds it every tick
        ...
    # or by hand (a replay):  live.begin(); live.offer(batch); rows = live.drain()

It is the recorder's side consumer (`recorder.sidecar.SideConsumer`, matched structurally: the
detectors never import the recorder). `offer` copies the tick's zeroed counts into a ring of
samples in shared memory and bumps a shared counter: no lock is shared with the child, nothing is
pickled and no system call is made, so the loop can never wait on the detector (nor be switched
out for it: the child looks at the counter on its own clock, every `poll_s`, rather than being
woken by the loop). The child predicts on every window it has not answered yet, up to
`max_batch` at once; when it lags further than that it answers the newest windows and reports the
skipped ones as dropped. Answers come back on a pipe, read without waiting by `drain`, which
applies the detection rule (`detectors.rule`). Closing the other pipe tells the child to exit.

A detector that raises, returns nonsense, hangs (no answer within `stall_s`) or whose process
dies (SIGKILL) only ends the detection: the runner marks itself dead with the reason (`failure`),
logs it once, ends the child, and takes no more windows; the recording goes on. `close` ends the
child within a deadline whatever it is doing, and on Linux the child dies with its parent.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import select
import signal
import struct
import sys
import time
import traceback
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol, Self

import numpy as np
import numpy.typing as npt

from detectors.base import Detector
from detectors.errors import DetectorError
from detectors.rule import RULE_TEXT, ConsecutiveRule
from schemas.detection import DetectorOutputRows
from schemas.metadata import DetectorInfo

log = logging.getLogger(__name__)

RUNNER = "child process"
PREDICT_TIMES = 4096
# Messages from the child: a 32-byte header (kind, dropped, predict ns, monotonic ns when sent)
# then the payload. The monotonic clock is the system's, the same in both processes.
_HEAD = struct.Struct("<qqqq")
_READY, _ANSWERS, _ERROR = 1, 2, 3
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
# Header slots shared with the child: samples written, first sample of the current trial.
_WRITTEN, _START = 0, 1


class SampleBatch(Protocol):
    """What `offer` reads of a tick's sync samples (a `recorder.sync.SyncBatch` fits)."""

    @property
    def seq(self) -> npt.NDArray[np.int64]: ...
    @property
    def stamp_ns(self) -> npt.NDArray[np.int64]: ...
    @property
    def pressure_zeroed_counts(self) -> npt.NDArray[np.float64]: ...


@dataclass(frozen=True, kw_only=True)
class LiveConfig:
    """How the child is fed and watched."""

    max_batch: int = 64  # windows per predict call; a lagging child drops the older ones
    ring_samples: int = 0  # samples kept in shared memory; 0: max(4096, 8 windows)
    start_timeout_s: float = 30.0  # for the child to start, load the detector and predict once
    # No answer for this long while windows wait: the detector hangs, and is ended. Generous: a
    # loaded machine can starve the child for a second or two without anything being wrong.
    stall_s: float = 5.0
    close_timeout_s: float = 1.0  # for the child to exit by itself before it is terminated
    poll_s: float = 0.005  # how often an idle child looks for new samples (adds half of it to latency)
    start_method: str = "spawn"  # never fork: the recorder has threads running

    def __post_init__(self) -> None:
        if self.max_batch < 1:
            raise DetectorError(f"max_batch must be >= 1, got {self.max_batch}")
        for name in ("start_timeout_s", "stall_s", "close_timeout_s", "poll_s"):
            if not getattr(self, name) > 0:
                raise DetectorError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.start_method not in ("spawn", "forkserver"):
            raise DetectorError(f"start_method must be spawn or forkserver, got {self.start_method!r}")


class LiveDetector:
    """Runs a detector's `predict` in a child process on the windows of a live sample stream."""

    def __init__(self, detector: Detector, config: LiveConfig | None = None) -> None:
        self.detector = detector
        self.config = config or LiveConfig()
        spec = detector.input
        self.window = int(spec.window)
        self.channels = np.asarray(spec.channels, dtype=np.intp)
        if (
            self.window < 1
            or self.channels.size < 1
            or (self.channels < 0).any()
            or (self.channels > 5).any()
        ):
            raise DetectorError(f"{detector.identity.name}: unusable input {spec}")
        self.ring = max(self.config.ring_samples or 4096, 8 * self.window, 2 * self.config.max_batch)
        self._all_channels = self.channels.tolist() == list(range(6))
        self._rule = ConsecutiveRule()
        self._process: Any = None
        self._wake: mpc.Connection | None = None
        self._answers: mpc.Connection | None = None
        self._poller: select.poll | None = None
        self._samples: npt.NDArray[np.float32] = np.zeros((0, self.channels.size), np.float32)
        self._header: npt.NDArray[np.int64] = np.zeros(2, np.int64)
        self._seq = np.zeros(self.ring, dtype=np.int64)
        self._stamp = np.zeros(self.ring, dtype=np.int64)
        self._offered_ns = np.zeros(self.ring, dtype=np.int64)  # when each sample was offered
        self._written = 0  # samples written into the ring, ever
        self._start = 0  # the current trial's first sample
        self._oldest_wait: float | None = None  # when the oldest unanswered window was offered
        self.failure: str | None = None
        self.offered = 0  # windows of this trial offered to the child
        self.answered = 0
        self.dropped = 0  # skipped by a lagging child, or overwritten before it read them
        self.invalid = 0  # windows with non-finite counts (a dead barometer): not predicted
        self.late = 0  # answers that came after their trial ended
        self.predict_calls = 0
        # predict's time per call, the last PREDICT_TIMES calls of this trial (the p50/p99 of counters)
        self.inference_ns: collections.deque[int] = collections.deque(maxlen=PREDICT_TIMES)
        # offer to answer of each answer's newest window (queue, predict, the way back), likewise
        self.delay_ns: collections.deque[int] = collections.deque(maxlen=PREDICT_TIMES)

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> Self:
        """Start the child and wait until it has loaded the detector and answered a first window;
        DetectorError (and nothing left running) if it does not. On Linux the child dies with the
        thread that starts it: start it from the thread that outlives the recording (the main one)."""
        if self._process is not None:
            raise DetectorError("this live detector was already started")
        spawn = self.config.start_method == "spawn"
        ctx = mp.get_context("spawn") if spawn else mp.get_context("forkserver")
        samples = ctx.RawArray("f", self.ring * self.channels.size)
        header = ctx.RawArray("q", 2)
        wake_reader, wake_writer = ctx.Pipe(duplex=False)
        answer_reader, answer_writer = ctx.Pipe(duplex=False)
        setup = {"samples": samples, "header": header, "wake": wake_reader, "answers": answer_writer,
                 "window": self.window, "max_batch": self.config.max_batch,
                 "poll_s": self.config.poll_s}  # fmt: skip
        process = ctx.Process(
            target=_serve, args=(self.detector,), kwargs=setup, name="slipkit-detector", daemon=True
        )
        try:
            process.start()
        except Exception as exc:  # e.g. a detector that cannot be pickled
            raise DetectorError(f"cannot start the detector process: {exc}") from exc
        finally:
            wake_reader.close()  # the child's ends: a dead child then reads as EOF
            answer_writer.close()
        self._process, self._wake, self._answers = process, wake_writer, answer_reader
        # One poll object for the tick's look at the answers (Connection.poll builds a selector
        # per call, ~10 times the cost).
        self._poller = select.poll()
        self._poller.register(answer_reader.fileno(), select.POLLIN)
        self._samples = np.frombuffer(samples, dtype=np.float32).reshape(self.ring, self.channels.size)
        self._header = np.frombuffer(header, dtype=np.int64)
        try:
            self._wait_ready()
        except BaseException:
            self.close()
            raise
        return self

    def _wait_ready(self) -> None:
        assert self._answers is not None
        name = self.detector.identity.name
        deadline = time.monotonic() + self.config.start_timeout_s
        while time.monotonic() < deadline:
            if self._answers.poll(0.05):
                try:
                    kind, _, _, _, payload = _read(self._answers)
                except (EOFError, OSError):
                    break
                if kind == _READY:
                    return
                raise DetectorError(f"detector {name} failed to start: {payload.decode(errors='replace')}")
            if not self._process.is_alive():
                break
        self._process.join(0.5)  # one that just failed needs a moment to exit
        if self._process.is_alive():
            raise DetectorError(f"detector {name} did not start within {self.config.start_timeout_s:g} s")
        raise DetectorError(f"detector {name}'s process ended while starting ({_exit_text(self._process)})")

    def close(self) -> None:
        """End the child: it exits when its first pipe closes; one that does not within
        `close_timeout_s` (a hung predict) is killed (it ignores SIGTERM, see `_serve`)."""
        process, self._process = self._process, None
        for conn in (self._wake, self._answers):
            if conn is not None:
                conn.close()
        self._wake = self._answers = None
        self._poller = None
        if process is None:
            return
        process.join(self.config.close_timeout_s)
        if process.is_alive():
            process.kill()
            process.join(self.config.close_timeout_s)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        return self._process is not None and self.failure is None

    @property
    def pid(self) -> int | None:
        """The child's process id (None before start and after close)."""
        return None if self._process is None else int(self._process.pid)

    # -- the recorder's side consumer -----------------------------------------------------------
    def record(self) -> DetectorInfo:
        """The trial's `detector` metadata record."""
        identity = self.detector.identity
        spec = self.detector.input
        return DetectorInfo(
            name=identity.name,
            model_path=identity.model_path,
            model_sha256=identity.model_sha256,
            details=dict(identity.details),
            window=self.window,
            channels=tuple(int(c) for c in self.channels),
            rate_hz=float(spec.rate_hz),
            rule=RULE_TEXT,
            runner=RUNNER,
        )

    def begin(self) -> None:
        """A new trial: no window spans two trials, the rule and the counters start afresh
        (DetectorError if the child was never started or is closed; a dead one stays dead)."""
        if self._process is None and self.failure is None:
            raise DetectorError("start the live detector (start() or `with`) before recording with it")
        self._start = self._written
        self._header[_START] = self._start
        self._rule.reset()
        self._oldest_wait = None
        self.offered = self.answered = self.dropped = self.invalid = self.late = self.predict_calls = 0
        self.inference_ns.clear()
        self.delay_ns.clear()

    def offer(self, batch: SampleBatch) -> None:
        """Hand the tick's samples to the child; never waits, never raises."""
        if not self.alive:
            return
        k = len(batch.seq)
        if k == 0:
            return
        counts = batch.pressure_zeroed_counts
        if not self._all_channels:
            counts = counts[:, self.channels]
        first = self._written % self.ring
        if first + k <= self.ring:  # slices, not an index array: this runs in the loop's tick
            at: slice | npt.NDArray[np.int64] = slice(first, first + k)
        else:
            at = (self._written + np.arange(k)) % self.ring
        self._samples[at] = counts
        self._seq[at] = batch.seq
        self._stamp[at] = batch.stamp_ns
        self._offered_ns[at] = time.monotonic_ns()
        before = self._written - self._start
        self._written += k
        self._header[_WRITTEN] = self._written  # after the samples: the child reads it first
        windows = max(0, self._written - self._start - max(before, self.window - 1))
        if windows == 0:
            return
        self.offered += windows
        if self._oldest_wait is None:
            self._oldest_wait = time.monotonic()

    def drain(self, timeout_s: float = 0.0) -> DetectorOutputRows | None:
        """The answers that arrived, in order, with the detection rule applied (None: none).

        With `timeout_s`, wait that long at most for every window offered so far (the end of a
        trial). Marks the runner dead when the child failed, died or stalls.
        """
        if self._answers is None or self.failure is not None:
            return None
        parts: list[DetectorOutputRows] = []
        deadline = time.monotonic() + timeout_s
        while True:
            self._read_answers(parts)
            if self.failure is not None or self.pending == 0:
                break
            wait = deadline - time.monotonic()
            if wait <= 0:
                break
            assert self._answers is not None
            self._answers.poll(min(wait, 0.05))
        self._check_stall()
        return DetectorOutputRows.concatenate(parts) if parts else None

    @property
    def pending(self) -> int:
        """Windows offered and not yet answered, dropped or skipped."""
        return max(0, self.offered - self.answered - self.dropped - self.invalid)

    def counters(self) -> dict[str, int]:
        """This trial's counts, for its diagnostics."""
        ns = np.asarray(list(self.inference_ns) or [0], dtype=np.int64)  # one copy: the loop appends
        delay = np.asarray(list(self.delay_ns) or [0], dtype=np.int64)
        return {
            "offered": self.offered,
            "answered": self.answered,
            "dropped": self.dropped,
            "invalid": self.invalid,
            "unanswered": self.pending,
            "predict_calls": self.predict_calls,
            "predict_p50_us": int(np.percentile(ns, 50) // 1000),
            "predict_p99_us": int(np.percentile(ns, 99) // 1000),
            "answer_delay_p50_us": int(np.percentile(delay, 50) // 1000),
            "answer_delay_p99_us": int(np.percentile(delay, 99) // 1000),
        }

    # -- answers --------------------------------------------------------------------------------
    def _read_answers(self, parts: list[DetectorOutputRows]) -> None:
        conn = self._answers
        assert conn is not None
        progressed = False
        try:
            while self._ready():
                kind, count, value, sent_ns, payload = _read(conn)
                if kind == _ERROR:
                    self._die(payload.decode(errors="replace"))
                    return
                if kind == _ANSWERS:
                    progressed = True
                    rows = self._rows(count, value, sent_ns, payload)
                    if rows is not None:
                        parts.append(rows)
        except (EOFError, OSError):
            self._die(f"the detector process ended ({_exit_text(self._process)})")
        if progressed:  # the stall clock restarts at every answer
            self._oldest_wait = time.monotonic() if self.pending > 0 else None

    def _ready(self) -> bool:
        """An answer (or the end of the pipe) waits to be read."""
        assert self._poller is not None
        return bool(self._poller.poll(0))

    def _rows(self, dropped: int, predict_ns: int, sent_ns: int, payload: bytes) -> DetectorOutputRows | None:
        """One answer message: window ends (ascending), probabilities (NaN: not predicted), and
        how many older windows the child dropped before them."""
        n = len(payload) // 12
        ends = np.frombuffer(payload, dtype=np.int64, count=n)
        probability = np.frombuffer(payload, dtype=np.float32, count=n, offset=8 * n).copy()
        if predict_ns:
            self.inference_ns.append(predict_ns)
            self.predict_calls += 1
        first_current = self._start + self.window - 1  # answers from before `begin` are late
        if n and ends[0] < first_current:
            current = ends >= first_current
            self.late += int(np.count_nonzero(~current))
            ends, probability = ends[current], probability[current]
        if ends.size == 0 and n:
            return None  # all late; so are the windows it dropped
        self.dropped += dropped
        usable = None
        if np.isnan(probability).any():  # windows with non-finite counts: not predicted
            usable = ~np.isnan(probability)
            self.invalid += int(ends.size - np.count_nonzero(usable))
        oldest = self._written - self.ring  # an answer whose sample left the ring has no seq
        if ends.size and ends[0] < oldest:
            gone = ends < oldest
            self.dropped += int(np.count_nonzero(gone if usable is None else gone & usable))
            usable = ~gone if usable is None else usable & ~gone
        if usable is not None:
            ends, probability = ends[usable], probability[usable]
        if ends.size == 0:
            return None
        self.answered += int(ends.size)
        self.delay_ns.append(sent_ns - int(self._offered_ns[int(ends[-1]) % self.ring]))
        first = int(ends[0]) % self.ring
        at = (
            slice(first, first + ends.size)
            if first + ends.size <= self.ring and ends[-1] - ends[0] == ends.size - 1
            else ends % self.ring
        )
        return DetectorOutputRows(
            sync_seq=self._seq[at].copy(),
            stamp_ns=self._stamp[at].copy(),
            probability=probability,
            slip=self._rule.apply(probability),
            inference_ns=np.full(ends.size, predict_ns, dtype=np.int64),
        )

    def _check_stall(self) -> None:
        waited = self._oldest_wait
        stalled = waited is not None and time.monotonic() - waited > self.config.stall_s
        if self.failure is None and self.pending > 0 and stalled:
            self._die(f"the detector gave no answer for {self.config.stall_s:g} s (predict hangs)")

    def _die(self, reason: str) -> None:
        """Stop detecting: say why once, end the child (the recording goes on)."""
        if self.failure is not None:
            return
        self.failure = reason
        name = self.detector.identity.name
        log.error("live detector %s stopped: %s; the recording goes on without it", name, reason)
        process = self._process
        if process is not None and process.is_alive():
            process.kill()  # a hung or failing child is not worth waiting for


def _read(conn: mpc.Connection) -> tuple[int, int, int, int, bytes]:
    data = conn.recv_bytes()
    kind, count, value, sent_ns = _HEAD.unpack_from(data)
    return kind, count, value, sent_ns, data[_HEAD.size :]


def _exit_text(process: Any) -> str:
    if process is None:
        return "closed"
    # Its pipe closes a moment before it can be reaped: wait that moment (once, at most 5 ms).
    process.join(0.005)
    code = process.exitcode
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


# -- the child ------------------------------------------------------------------------------------
def _serve(
    detector: Detector,
    *,
    samples: Any,
    header: Any,
    wake: mpc.Connection,
    answers: mpc.Connection,
    window: int,
    max_batch: int,
    poll_s: float,
) -> None:
    """The child's loop: wait for samples, predict the unanswered windows, send the answers."""
    # Ctrl-C (or SIGTERM, SIGHUP) sent to the whole process group asks the recording to finish:
    # the parent decides when we end (closing our pipe; killing us if we hang). Should the parent
    # itself be killed, so are we, even inside a predict that never returns.
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)
    _die_with_parent()
    channels = len(detector.input.channels)
    ring_flat = np.frombuffer(samples, dtype=np.float32)
    ring = ring_flat.reshape(-1, channels)
    size = ring.shape[0]
    shared = np.frombuffer(header, dtype=np.int64)
    offsets = np.arange(-window + 1, 1, dtype=np.int64)
    try:
        _check(detector.predict(np.zeros((1, window, channels), np.float32)), 1)  # loads lazily, first
    except Exception as exc:
        answers.send_bytes(_HEAD.pack(_ERROR, 0, 0, 0) + _describe(exc).encode())
        return
    answers.send_bytes(_HEAD.pack(_READY, 0, 0, 0))
    done = -1  # the last window end answered (or dropped)
    while True:
        written, start = int(shared[_WRITTEN]), int(shared[_START])
        first = max(done + 1, start + window - 1)
        if first >= written:  # nothing new: look again in a moment, or end when the parent says so
            try:
                if wake.poll(poll_s):
                    wake.recv_bytes()  # the parent only ever closes this pipe: EOF
            except (EOFError, OSError):
                return
            continue
        ends = np.arange(first, written, dtype=np.int64)
        dropped = max(0, ends.size - max_batch)
        ends = ends[dropped:]  # lagging: answer the newest windows
        windows = ring[(ends[:, None] + offsets) % size]  # a copy
        overwritten = ends - window + 1 < int(shared[_WRITTEN]) - size  # written over meanwhile
        dropped += int(np.count_nonzero(overwritten))
        ends, windows = ends[~overwritten], windows[~overwritten]
        done = int(written - 1)
        probability = np.full(ends.size, np.nan, dtype=np.float32)
        valid = np.isfinite(windows).all(axis=(1, 2))
        t0 = time.perf_counter_ns()
        try:
            if valid.any():
                probability[valid] = _check(detector.predict(windows[valid]), int(valid.sum()))
        except Exception as exc:
            answers.send_bytes(_HEAD.pack(_ERROR, 0, 0, 0) + _describe(exc).encode())
            return
        elapsed = time.perf_counter_ns() - t0 if valid.any() else 0
        payload = ends.tobytes() + probability.tobytes()
        answers.send_bytes(_HEAD.pack(_ANSWERS, dropped, elapsed, time.monotonic_ns()) + payload)


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when the thread that started it ends (prctl PR_SET_PDEATHSIG);
    elsewhere the child still ends at the EOF of its pipe, unless its predict hangs."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError) as exc:  # no prctl: the pipe's EOF is the only way down
        log.debug("prctl(PR_SET_PDEATHSIG) failed: %s", exc)


def _check(probability: Any, n: int) -> npt.NDArray[np.float32]:
    """predict's answer as (n,) float32 in [0, 1], or an error saying what it returned."""
    out = np.asarray(probability, dtype=np.float32)
    if out.shape != (n,):
        raise DetectorError(f"predict returned shape {out.shape} for {n} windows, not ({n},)")
    if not (np.isfinite(out).all() and (out >= 0).all() and (out <= 1).all()):
        raise DetectorError("predict returned values outside [0, 1]")
    return out


def _describe(exc: BaseException) -> str:
    where = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
    at = f" (at {where[0].filename}:{where[0].lineno})" if where else ""
    return f"predict raised {type(exc).__name__}: {exc}{at}"
