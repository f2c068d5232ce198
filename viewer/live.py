"""The live view of a recording: samples go to Rerun from a background thread, never from the loop.

    view = LiveView(LiveViewConfig(trial=info, sensor_to_tcp=rig.sensor_to_tcp))
    view.start()                 # returns at once; connecting happens on the worker thread
    view.wait_ready(2.0)         # optional: let the sink open before the loop starts
    view.offer(sync_sample)      # from the 100 Hz loop: a non-blocking append, ~4 µs
    view.offer_state(maneuver_state)
    view.offer_detector(rows)    # a live detector's answers (config.detector: the blueprint's lane)
    view.stop()                  # bounded wait; the worker is a daemon thread

`offer` appends the message to a bounded queue (a deque: no lock, no thread woken) and returns; a
full queue drops the message and counts it (`dropped`). The worker takes what arrived every
`batch_interval_s`, labels it with the labeller's pure functions and sends it with `send_columns`
(the same code as the offline logger), yielding the GIL between streams so the loop's thread waits
at most for one step.
Rerun failures never reach the caller: an unreachable viewer, a failed spawn or a logging error is
logged once as a warning, the worker then discards samples (`discarded`) and, for a viewer given by
URL, looks for it again every `retry_interval_s`.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Protocol
from urllib.parse import urlsplit

import numpy as np
import polars as pl
import rerun as rr
import rerun.blueprint as rrb

from labeller.config import LabelConfig
from labeller.label import label_samples
from schemas.detection import DetectorOutputRows
from schemas.metadata import TrialInfo
from viewer import entities as ent
from viewer.blueprint import APPLICATION_ID, trial_blueprint
from viewer.document import trial_markdown
from viewer.errors import ViewerError
from viewer.process import grpc_url, port_open, spawn_viewer
from viewer.series import (
    LaneState,
    StreamOptions,
    log_detector_rows,
    log_maneuver_rows,
    log_styles,
    log_sync_rows,
)
from viewer.surfaces import SurfaceGeometry, surface_archetype, surface_geometry

log = logging.getLogger(__name__)

SINKS: Final = ("connect", "spawn", "save")
_SYNC, _STATE, _DETECTOR = 0, 1, 2
_VECTORS: Final = ("pressure_kpa", "pressure_zeroed_kpa", "pressure_zeroed_counts", "tcp_pose", "tcp_speed",
                   "tcp_force")  # fmt: skip


class _Stamp(Protocol):
    @property
    def sec(self) -> int: ...
    @property
    def nanosec(self) -> int: ...


class _Header(Protocol):
    @property
    def stamp(self) -> _Stamp: ...


class _PressuresLike(Protocol):
    @property
    def seq(self) -> int: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def pressure_kpa(self) -> Sequence[float]: ...
    @property
    def pressure_zeroed_kpa(self) -> Sequence[float]: ...
    @property
    def pressure_zeroed_counts(self) -> Sequence[float]: ...


class _MotionLike(Protocol):
    @property
    def tcp_pose(self) -> Sequence[float]: ...
    @property
    def tcp_speed(self) -> Sequence[float]: ...
    @property
    def tcp_force(self) -> Sequence[float]: ...


class SyncSampleLike(_PressuresLike, _MotionLike, Protocol):
    """A slipkit_msgs/msg/SyncSample message (the message object itself fits)."""

    @property
    def header(self) -> _Header: ...
    @property
    def robot_valid(self) -> bool: ...


class _RobotLike(_MotionLike, Protocol):
    @property
    def valid(self) -> bool: ...


class SyncResultLike(_PressuresLike, Protocol):
    """An in-memory sync sample record: the robot state nested, no header."""

    @property
    def robot(self) -> _RobotLike: ...


class ManeuverStateLike(Protocol):
    """A slipkit_msgs/msg/ManeuverState or the executor's maneuvers.executor.CycleRecord (no header)."""

    @property
    def stamp_ns(self) -> int: ...
    @property
    def phase(self) -> int: ...
    @property
    def target_force_n(self) -> float: ...
    @property
    def measured_force_n(self) -> float: ...


@dataclass(frozen=True, kw_only=True)
class LiveViewConfig:
    """Where the live view goes and how it batches. All sinks bind or connect on loopback by default.

    sink: "connect" to a running viewer at `url`, "spawn" a native viewer on `port`, or "save" to
    the .rrd `save_path`.
    """

    sink: str = "connect"
    url: str = grpc_url(9876)
    port: int = 9876
    save_path: Path | None = None
    trial: TrialInfo | None = None  # names the recording, places the surface, fills the document
    configuration: Mapping[str, Any] | None = None  # the software configuration (a surface_top_m in it)
    sensor_to_tcp: tuple[float, ...] = (0.0,) * 6
    raw_counts: bool = False
    label: LabelConfig = field(default_factory=LabelConfig)
    queue_size: int = 1000  # messages (10 s of samples at 100 Hz)
    batch_interval_s: float = 0.1
    retry_interval_s: float = 5.0
    connect_timeout_s: float = 0.5
    trail_s: float = 30.0
    wall_offset_ns: int | None = None  # wall - monotonic ns (TrialWriter.anchor); None: measured at start
    detector: bool = False  # a live detector's answers come too (`offer_detector`): show its lane

    def __post_init__(self) -> None:
        if self.sink not in SINKS:
            raise ViewerError(f"live view sink must be one of {', '.join(SINKS)}, got {self.sink!r}.")
        if self.sink == "save" and self.save_path is None:
            raise ViewerError("a live view saved to a file needs save_path (an .rrd path).")
        if self.sink == "connect":
            parts = urlsplit(self.url)
            if parts.hostname is None or parts.port is None:
                raise ViewerError(
                    f"live view url must look like rerun+http://HOST:PORT/proxy, got {self.url!r}."
                )
        if not 1 <= self.port <= 65535:
            raise ViewerError(f"live view port must be 1..65535, got {self.port}.")
        if len(self.sensor_to_tcp) != 6:
            raise ViewerError(f"sensor_to_tcp must be 6 numbers, got {self.sensor_to_tcp!r}.")
        if self.queue_size < 1:
            raise ViewerError(f"live view queue_size must be >= 1, got {self.queue_size}.")
        for name in ("batch_interval_s", "retry_interval_s", "connect_timeout_s", "trail_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ViewerError(f"live view {name} must be a finite number > 0, got {value!r}.")


class LiveView:
    """Streams offered samples to Rerun on a daemon thread; see the module docstring."""

    def __init__(self, config: LiveViewConfig | None = None) -> None:
        self.config = config or LiveViewConfig()
        # deque append/popleft are atomic: the loop appends, only the worker pops; no lock, no wake-up
        self._queue: collections.deque[tuple[int, Any, int | None]] = collections.deque()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread: threading.Thread | None = None
        self._rec: rr.RecordingStream | None = None
        self._lanes = LaneState()
        self._last_sample = 0
        self._warned = False
        self._next_retry = 0.0
        trial = self.config.trial
        self._surface: SurfaceGeometry | None = None
        if trial is not None:
            self._surface = surface_geometry(trial, configuration=self.config.configuration)
        self._recording_id = uuid.uuid4()  # one recording across reconnects
        offset = self.config.wall_offset_ns
        self._wall_offset_ns = time.time_ns() - time.monotonic_ns() if offset is None else offset
        self.dropped = 0  # offered while the queue was full
        self.discarded = 0  # taken from the queue while no viewer was reachable
        self.sent = 0  # sent to Rerun
        self.status = "idle"  # idle, connecting, live, offline, stopped

    # -- the caller's side (the recording loop) ---------------------------------------------
    def start(self) -> None:
        """Start the worker thread; returns at once."""
        if self._thread is not None:
            raise ViewerError("this live view was already started; make a new LiveView to start again.")
        self.status = "connecting"
        self._thread = threading.Thread(target=self._run, name="slipkit-live-view", daemon=True)
        self._thread.start()

    def wait_ready(self, timeout_s: float = 2.0) -> bool:
        """Wait until the worker has opened its sink (or given up on it); True if it did in time.

        Optional: call it before the loop starts so the sink's set-up does not overlap the loop.
        """
        return self._ready.wait(timeout_s)

    def offer(self, sample: SyncSampleLike | SyncResultLike, wall_ns: int | None = None) -> bool:
        """Queue one sync sample without blocking; False (and `dropped` + 1) if the queue is full.

        `sample` is a /sync/sample message or an in-memory record; its host time is `wall_ns`,
        else its header stamp, else its `stamp_ns` (monotonic) + the wall-clock offset.
        """
        return self._put(_SYNC, sample, wall_ns)

    def offer_state(self, state: ManeuverStateLike, wall_ns: int | None = None) -> bool:
        """Queue one /maneuver/state message (or executor CycleRecord) without blocking, like `offer`."""
        return self._put(_STATE, state, wall_ns)

    def offer_detector(self, rows: DetectorOutputRows) -> bool:
        """Queue a live detector's answers (one tick's rows) without blocking, like `offer`; they
        are plotted at their samples' host time (stamp_ns + the wall-clock offset)."""
        return self._put(_DETECTOR, rows, None)

    @property
    def queued(self) -> int:
        """Messages offered and not yet taken by the worker (a producer that may wait, such as a
        replay, waits while this is at `queue_size` instead of losing samples)."""
        return len(self._queue)

    def _put(self, kind: int, message: object, wall_ns: int | None) -> bool:
        if len(self._queue) >= self.config.queue_size:
            self.dropped += 1
            return False
        self._queue.append((kind, message, wall_ns))
        return True

    def stop(self, timeout_s: float = 2.0) -> None:
        """Send what is queued and stop the worker, waiting at most `timeout_s`."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.info("live view: the worker is still closing its Rerun sink; leaving it (daemon thread)")
        self.status = "stopped"

    def __enter__(self) -> LiveView:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    # -- the worker ---------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            try:
                self._open()
            finally:
                self._ready.set()
            while True:
                stopping = self._stop.is_set()
                batch = self._collect(0.0 if stopping else self.config.batch_interval_s)
                self._handle(batch)
                if stopping and not self._queue:
                    break
        except Exception as exc:  # the live view must never take the recording down
            self._warn(f"live view stopped after an unexpected error: {exc!r}")
        finally:
            self._close()

    def _collect(self, window_s: float) -> list[tuple[int, Any, int | None]]:
        """Sleep `window_s` (early on stop), then take what is queued.

        The worker never waits on the queue itself, so a put from the loop wakes no thread.
        """
        if window_s > 0:
            self._stop.wait(window_s)
        items: list[tuple[int, Any, int | None]] = []
        while self._queue and len(items) < self.config.queue_size:
            items.append(self._queue.popleft())
        return items

    def _handle(self, batch: list[tuple[int, Any, int | None]]) -> None:
        now = time.monotonic()
        if now >= self._next_retry:
            self._next_retry = now + self.config.retry_interval_s
            try:
                self._check_connection()
            except Exception as exc:
                self._go_offline(
                    f"live view: connecting to Rerun failed ({exc}); the recording goes on without it"
                )
        if not batch:
            return
        if self._rec is None:
            self.discarded += len(batch)
            return
        try:
            self._send(batch)
            self.sent += len(batch)
        except Exception as exc:
            self.discarded += len(batch)
            self._go_offline(f"live view: logging to Rerun failed ({exc}); the recording goes on without it")

    def _open(self) -> None:
        cfg = self.config
        self._next_retry = time.monotonic() + cfg.retry_interval_s
        if cfg.sink == "connect":
            self._check_connection()
            return
        rec = self._new_recording()
        blueprint = self._blueprint()
        try:
            if cfg.sink == "save" and cfg.save_path is not None:
                rec.save(cfg.save_path, default_blueprint=blueprint)
            else:
                rec.connect_grpc(spawn_viewer(port=cfg.port), default_blueprint=blueprint)
            self._attach(rec)
        except Exception as exc:
            self._go_offline(
                f"live view: cannot open the {cfg.sink} sink ({exc}); the recording goes on without it"
            )

    def _check_connection(self) -> None:
        """For a viewer given by URL: connect when it is there, go offline when it went away."""
        cfg = self.config
        if cfg.sink != "connect":
            return
        parts = urlsplit(cfg.url)
        reachable = port_open(parts.hostname or "", parts.port or 0, cfg.connect_timeout_s)
        if reachable and self._rec is None:
            rec = self._new_recording()
            rec.connect_grpc(cfg.url, default_blueprint=self._blueprint())
            self._attach(rec)
            log.info("live view: streaming to %s", cfg.url)
        elif not reachable:
            self._go_offline(
                f"live view: no Rerun viewer at {cfg.url}; the recording goes on without a live view "
                f"(looking again every {cfg.retry_interval_s:g} s)"
            )

    def _blueprint(self) -> rrb.Blueprint:
        top = self._surface.top_m if self._surface is not None else None
        cfg = self.config
        return trial_blueprint(
            raw_counts=cfg.raw_counts, trail_s=cfg.trail_s, live=True, look_at_m=top, detector=cfg.detector
        )

    def _new_recording(self) -> rr.RecordingStream:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=self._recording_id)
        trial = self.config.trial
        rec.send_recording_name(f"{trial.trial_id} (live)" if trial is not None else "live")
        return rec

    def _attach(self, rec: rr.RecordingStream) -> None:
        """Static styles and the metadata, then the recording is live."""
        cfg = self.config
        streams = StreamOptions(raw_counts=cfg.raw_counts, label=cfg.label)
        log_styles(rec, streams, maneuver=True, detector=cfg.detector)
        rec.log(ent.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, strict=True)
        if cfg.trial is not None and self._surface is not None:
            rec.log(ent.SURFACE, surface_archetype(self._surface), static=True, strict=True)
            text = trial_markdown(cfg.trial, surface=self._surface, notes=["live view"])
            rec.log(
                ent.TRIAL_DOCUMENT,
                rr.TextDocument(text, media_type="text/markdown"),
                static=True,
                strict=True,
            )
        self._lanes = LaneState()
        self._rec = rec
        self.status = "live"

    def _go_offline(self, message: str) -> None:
        self._warn(message)
        rec, self._rec = self._rec, None
        self.status = "offline"
        if rec is not None:
            try:
                rec.disconnect()
            except Exception as exc:
                log.debug("live view: disconnect failed: %s", exc)

    def _warn(self, message: str) -> None:
        if not self._warned:
            self._warned = True
            log.warning("%s", message)
        else:
            log.debug("%s", message)

    def _send(self, batch: list[tuple[int, Any, int | None]]) -> None:
        rec = self._rec
        assert rec is not None
        cfg = self.config
        samples = [(m, w) for kind, m, w in batch if kind == _SYNC]
        states = [(m, w) for kind, m, w in batch if kind == _STATE]
        if samples:
            frame = sync_frame(samples, self._wall_offset_ns)
            _yield_gil()
            labelled = label_samples(frame, sensor_to_tcp=cfg.sensor_to_tcp, config=cfg.label)
            _yield_gil()
            host = frame.get_column("log_time_ns").to_numpy()
            sample = frame.get_column("seq").cast(pl.Int64).to_numpy()
            self._last_sample = int(sample[-1])
            log_sync_rows(rec, labelled, StreamOptions(raw_counts=cfg.raw_counts, label=cfg.label),
                          self._lanes, host_time_ns=host, sample=sample, pause=_yield_gil)  # fmt: skip
        if states:
            frame = state_frame(states, self._wall_offset_ns)
            host = frame.get_column("log_time_ns").to_numpy()
            sample = np.full(frame.height, self._last_sample, dtype=np.int64)
            log_maneuver_rows(rec, frame, self._lanes, host_time_ns=host, sample=sample)
        answers = [m for kind, m, _ in batch if kind == _DETECTOR]
        if answers:
            rows = DetectorOutputRows.concatenate(answers)
            log_detector_rows(
                rec,
                rows.probability.astype(np.float64),
                rows.slip.astype(np.float64),
                host_time_ns=rows.stamp_ns + self._wall_offset_ns,
                sample=rows.sync_seq,
            )

    def _close(self) -> None:
        rec, self._rec = self._rec, None
        if rec is None:
            return
        try:
            rec.flush(timeout_sec=1.0)
        except Exception as exc:
            log.debug("live view: final flush failed: %s", exc)
        try:
            rec.disconnect()
        except Exception as exc:
            log.debug("live view: disconnect failed: %s", exc)


def _yield_gil() -> None:
    """Release the GIL for a moment: a thread waiting for it (the recording loop) runs first."""
    time.sleep(0)


def host_time_ns(message: Any, wall_ns: int | None, wall_offset_ns: int) -> int:
    """A message's host (wall-clock) time: given, else its header stamp, else stamp_ns + offset."""
    if wall_ns is not None:
        return int(wall_ns)
    header = getattr(message, "header", None)
    if header is not None:
        return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return int(message.stamp_ns) + wall_offset_ns


def sync_frame(samples: Sequence[tuple[Any, int | None]], wall_offset_ns: int = 0) -> pl.DataFrame:
    """The /sync/sample frame (TrialReader's column names) of a batch of (sample, wall_ns)."""
    messages = [m for m, _ in samples]
    robots = [getattr(m, "robot", None) or m for m in messages]  # a record may nest the robot state
    columns: dict[str, Any] = {
        "log_time_ns": np.asarray([host_time_ns(m, w, wall_offset_ns) for m, w in samples], dtype=np.int64),
        "seq": np.asarray([m.seq for m in messages], dtype=np.int64),
        "stamp_ns": np.asarray([m.stamp_ns for m in messages], dtype=np.int64),
        "robot_valid": np.asarray(
            [bool(getattr(r, "valid", getattr(r, "robot_valid", False))) for r in robots], dtype=np.bool_
        ),
    }
    for name in _VECTORS:
        owners = robots if name.startswith("tcp_") else messages
        values = np.asarray([getattr(o, name) for o in owners], dtype=np.float64).reshape(len(samples), 6)
        for i in range(6):
            columns[f"{name}_{i}"] = values[:, i]
    return pl.DataFrame(columns)


def state_frame(states: Sequence[tuple[Any, int | None]], wall_offset_ns: int = 0) -> pl.DataFrame:
    """The /maneuver/state columns the live view plots, of a batch of (state, wall_ns)."""
    messages = [m for m, _ in states]
    return pl.DataFrame(
        {
            "log_time_ns": np.asarray(
                [host_time_ns(m, w, wall_offset_ns) for m, w in states], dtype=np.int64
            ),
            "stamp_ns": np.asarray([m.stamp_ns for m in messages], dtype=np.int64),
            "phase": np.asarray([int(m.phase) for m in messages], dtype=np.int64),
            "target_force_n": np.asarray([m.target_force_n for m in messages], dtype=np.float64),
            "measured_force_n": np.asarray([m.measured_force_n for m in messages], dtype=np.float64),
        }
    )
