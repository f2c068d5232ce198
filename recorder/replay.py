"""Play recorded trials back as a live rig, to consumers: the recorder's replay.

    stats = replay_trials([path], rate=1.0, consumers=[detector])     # real pace
    stats = replay_trials(paths, rate=None, consumers=[collector])    # as fast as possible
    stats = replay_trials(paths, rate=None, consumers=[], out_dir=d)  # re-synchronised files

Each trial's raw streams (`/takktile/raw` with its calibration, `/robot/state`) become replay
sources (`recorder.trialreplay`) of a real `RecordingSession`, so they go through the recorder's
own handlers and `SyncLoop`, one trial after the other. `rate=None` runs on a `VirtualClock` as
fast as possible (the replay's coarse ticks, `recorder.replaygrid`); `rate=r` on a
`PacedClock`: recorded time at r x real pace, a tick every period, each sample delivered once its
receive time has come, so the loop drains one or two frames per tick as it did live.

Consumers are fed through `recorder.replayfeed.ConsumerFeed` (a queue and a thread each): a
consumer that raises is logged and counted, one that is slow loses calls at a paced rate (never
slowing the loop) and slows an as-fast-as-possible replay to its own pace (never losing any).
Nothing is written unless `out_dir` is given; the sync configuration is the one the trial was
recorded with (its `software` record), unless `sync` says otherwise. (`recorder.trialreplay`
re-synchronises one trial into a file with the default configuration.)
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from recorder.clock import PacedClock, ReplayClock, VirtualClock
from recorder.errors import RecorderConfigError, ReplayError
from recorder.replayfeed import ConsumerFeed
from recorder.session import RecordingSession
from recorder.sidecar import SideConsumer
from recorder.sync import SyncConfig
from recorder.trialreplay import replayable_records, trial_session
from schemas import topics
from schemas.trial import PARTIAL_SUFFIX, TrialReader, check_trial_path

log = logging.getLogger(__name__)

#: What every replay plays (and `/ft/wrench` when the FT300 was the force source).
RAW_STREAMS = (topics.TAKKTILE_RAW, topics.ROBOT_STATE)


@dataclass(frozen=True, kw_only=True)
class ReplayProgress:
    """Where a replay is (handed to `progress` after every tick: keep the callback cheap)."""

    trial: int  # index of the trial playing, from 0
    trials: int
    path: Path
    synced: int  # this trial's sync samples so far
    samples: int  # every trial's so far
    virtual_s: float  # recorded time played so far, every trial's
    wall_s: float  # since the replay began


@dataclass(frozen=True, kw_only=True)
class TrialReplay:
    """One trial's replay."""

    path: Path
    samples: int
    virtual_s: float
    wall_s: float  # reading the trial included
    late_ticks: int
    skipped_deadlines: int
    written: Path | None  # the re-synchronised trial, when `out_dir` was given


@dataclass(frozen=True, kw_only=True)
class ConsumerStats:
    """What became of one consumer's calls."""

    name: str  # its class name
    errors: int  # calls that raised
    dropped_samples: int  # sync samples it never got (its queue full, or it stalled)
    stalled: bool  # it stopped taking calls (fed no more)


@dataclass(frozen=True, kw_only=True)
class ReplayStats:
    """What a replay did, and how well it kept time."""

    rate: float | None  # None: as fast as possible
    trials: tuple[TrialReplay, ...]
    samples: int
    wall_s: float
    virtual_s: float
    late_ticks: int  # ticks that woke more than `SyncConfig.late_tick_ns` after their deadline
    tick_error_p50_ms: float | None  # |wall interval between ticks - period / rate|; None at max
    tick_error_p99_ms: float | None
    consumers: tuple[ConsumerStats, ...]  # in the order given
    stopped: bool  # ended early by `stop`

    @property
    def consumer_errors(self) -> int:
        """Consumer calls that raised, over every consumer."""
        return sum(c.errors for c in self.consumers)

    @property
    def dropped_samples(self) -> int:
        """Sync samples not delivered, summed over the consumers."""
        return sum(c.dropped_samples for c in self.consumers)

    @property
    def pace(self) -> float:
        """Recorded seconds played per wall second."""
        return self.virtual_s / self.wall_s if self.wall_s > 0 else math.inf


def replay_trials(
    paths: Sequence[Path],
    *,
    rate: float | None,
    consumers: Sequence[object] = (),
    out_dir: Path | None = None,
    sync: SyncConfig | None = None,
    progress: Callable[[ReplayProgress], None] | None = None,
    stop: threading.Event | None = None,
    queue_size: int = 256,
    detector: SideConsumer | None = None,
) -> ReplayStats:
    """Replay `paths` in order at `rate` x real pace (None: as fast as possible) to `consumers`.

    Every path is checked before the first plays (ReplayError or TrialError with the reason).
    `out_dir`: write OUT_DIR/<stem>.mcap per trial (never over an existing file). `stop`: set it
    from another thread to end the replay after the current tick (what was delivered is synced).
    `detector`: a live detector each trial's session runs beside its loop (`recorder.sidecar`),
    its answers written on /detector/output of the `out_dir` trials; the caller closes it.
    """
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise RecorderConfigError(f"the replay rate must be a finite number > 0 (or max), got {rate}")
    paths = [Path(p) for p in paths]
    if not paths:
        raise ReplayError("no trials to replay")
    recorded = [check_replayable(path) for path in paths]
    if out_dir is not None:
        _check_outputs(paths, out_dir)
    feeds = [ConsumerFeed(c, block=rate is None, maxsize=queue_size) for c in consumers]
    run = _Run(paths=paths, rate=rate, feeds=feeds, progress=progress, stop=stop, detector=detector)
    try:
        for index, path in enumerate(paths):
            if stop is not None and stop.is_set():
                break
            run.play(index, path, out_dir, sync or recorded[index])
    finally:
        for feed in feeds:
            feed.close()
    return run.stats()


def check_replayable(path: Path) -> SyncConfig | None:
    """Refuse, with the reason, a file that is not a finished trial with raw streams to replay;
    returns the sync configuration it was recorded with (None: not stored, or not valid now)."""
    if path.name.endswith(PARTIAL_SUFFIX):
        raise ReplayError(
            f"{path}: an unfinished recording (.partial); recover it first with `slipkit recover {path}`"
        )
    check_trial_path(path)
    with TrialReader(path) as reader:
        if not reader.finished:  # torn (a crash, a copy cut short) or damaged in its index
            raise ReplayError(
                f"{path}: not a finished trial file (damaged or cut short); "
                f"`slipkit recover {path}` repairs what it can"
            )
        counts = reader.message_counts()
        rig = reader.rig
        streams = (
            *RAW_STREAMS,
            *((topics.FT_WRENCH,) if rig is not None and rig.force_source == "ft300" else ()),
        )
        missing = [topic for topic in streams if counts.get(topic, 0) == 0]
        if missing:
            raise ReplayError(
                f"{path}: no {' or '.join(missing)} messages; only trials recorded with raw streams replay"
            )
        replayable_records(reader)
        software = reader.software
    return _sync_config(path, software.configuration.get("sync") if software is not None else None)


def _sync_config(path: Path, stored: object) -> SyncConfig | None:
    if not isinstance(stored, dict):
        return None
    known = {f.name for f in dataclasses.fields(SyncConfig)}
    try:
        return SyncConfig(**{k: v for k, v in stored.items() if k in known})
    except (TypeError, ValueError) as exc:
        log.warning("%s: its recorded sync configuration is unusable (%s); using the defaults", path, exc)
        return None


def _check_outputs(paths: Sequence[Path], out_dir: Path) -> None:
    if not out_dir.is_dir():
        raise ReplayError(f"{out_dir}: no such directory for the replayed trials")
    stems: dict[str, Path] = {}
    for path in paths:
        stem = _stem(path)
        if stem in stems:
            raise ReplayError(
                f"{stems[stem]} and {path} would both be written to {out_dir / (stem + '.mcap')}"
            )
        stems[stem] = path
        target = out_dir / f"{stem}.mcap"
        if target.exists() or target.with_name(target.name + PARTIAL_SUFFIX).exists():
            raise ReplayError(f"{target} exists; choose another output directory")


def _stem(path: Path) -> str:
    return path.name.removesuffix(".mcap")


class _Run:
    """The replay of a list of trials: one session each, the feeds shared."""

    def __init__(
        self,
        *,
        paths: Sequence[Path],
        rate: float | None,
        feeds: Sequence[ConsumerFeed],
        progress: Callable[[ReplayProgress], None] | None,
        stop: threading.Event | None,
        detector: SideConsumer | None,
    ) -> None:
        self.paths, self.rate, self.feeds, self.detector = paths, rate, feeds, detector
        self._progress, self._stop = progress, stop
        self._started = time.monotonic()
        self._done: list[TrialReplay] = []
        self._tick_errors: list[np.ndarray] = []

    def play(self, index: int, path: Path, out_dir: Path | None, sync: SyncConfig | None) -> None:
        started = time.monotonic()
        clock: ReplayClock = VirtualClock() if self.rate is None else PacedClock(self.rate)
        session = trial_session(
            path,
            out_dir,
            trial_id=_stem(path),
            sync=sync,
            clock=clock,
            taps=self.feeds,
            detector=self.detector,
        )
        samples_before = sum(t.samples for t in self._done)
        virtual_before = sum(t.virtual_s for t in self._done)

        def on_tick(synced: int) -> None:
            if self._stop is not None and self._stop.is_set():
                session.request_stop()
            if self._progress is not None:
                self._progress(
                    ReplayProgress(
                        trial=index,
                        trials=len(self.paths),
                        path=path,
                        synced=synced,
                        samples=samples_before + synced,
                        virtual_s=virtual_before + _elapsed_s(session),
                        wall_s=time.monotonic() - self._started,
                    )
                )

        for feed in self.feeds:
            feed.trial_start(path)
        result = session.replay(on_tick)
        for feed in self.feeds:
            feed.trial_end(path)
        if isinstance(clock, PacedClock):
            self._tick_errors.append(_tick_errors_ns(clock, session.config.sync_config.period_ns))
        status = session.status()
        self._done.append(
            TrialReplay(
                path=path,
                samples=result.timing.samples,
                virtual_s=status.elapsed_s,
                wall_s=time.monotonic() - started,
                late_ticks=status.late_ticks,
                skipped_deadlines=status.skipped_deadlines,
                written=result.path if result.written else None,
            )
        )

    def stats(self) -> ReplayStats:
        errors = np.concatenate(self._tick_errors) if self._tick_errors else np.zeros(0)
        p50, p99 = (
            (float(np.percentile(errors, 50)) / 1e6, float(np.percentile(errors, 99)) / 1e6)
            if errors.size
            else (None, None)
        )
        return ReplayStats(
            rate=self.rate,
            trials=tuple(self._done),
            samples=sum(t.samples for t in self._done),
            wall_s=time.monotonic() - self._started,
            virtual_s=sum(t.virtual_s for t in self._done),
            late_ticks=sum(t.late_ticks for t in self._done),
            tick_error_p50_ms=p50,
            tick_error_p99_ms=p99,
            consumers=tuple(
                ConsumerStats(
                    name=f.name, errors=f.errors, dropped_samples=f.dropped_samples, stalled=f.stalled
                )
                for f in self.feeds
            ),
            stopped=self._stop is not None and self._stop.is_set(),
        )


def _elapsed_s(session: RecordingSession) -> float:
    return session.status().elapsed_s


def _tick_errors_ns(clock: PacedClock, period_ns: int) -> np.ndarray:
    """|interval between successive wake-ups - the period in wall time|, ns."""
    wakes = np.asarray(clock.wakes_ns, dtype=np.int64)
    return np.abs(np.diff(wakes) - period_ns / clock.rate)
