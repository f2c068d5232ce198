"""RecordingSession: one trial, from connecting the devices to the finished file.

The library API behind `slipkit record` and `slipkit run`::

    session = RecordingSession(config, takktile=takktile_device, robot=robot_receiver)
    session.start()                       # connect, tare, wait for data, open the trial, loop
    ...
    state = session.latest_robot()        # RobotSample | None (force regulation)
    session.write_maneuver_state(phase=PHASE_SLIDE, commanded_twist=twist, ...)
    session.write("/my/topic", msg)       # any other stream, thread-safe
    live = session.subscribe()            # bounded queue of SyncBatch for a live view
    answers = session.subscribe_detector()  # bounded queue of the live detector's DetectorOutputRows
    print(session.status())               # snapshot for a live display
    result = session.stop()               # finish: the renamed .mcap and its TimingReport

A wrist force/torque sensor (`wrench=`, an `recorder.ft_stream.FtStream` or a factory; the rig's
`force_source` "ft300") is a third device: recorded raw on `/ft/wrench`, its wrench in
`/sync/sample` (`recorder.force`). A stream given open (the campaign took its tare) is used as it
is; the session closes it at the end either way.

A live detector (`RecorderConfig.detector`, a `recorder.sidecar.SideConsumer` such as
`detectors.live.LiveDetector`) sees every tick's samples; its answers are taken every 50 ms and
written on `/detector/output` with the sink's write batch. It can fail, hang or die without
costing the trial a sample (its end is a /diagnostics entry). The session does not own it: a campaign hands
the same one to every trial, and whoever made it closes it.

Devices are passed as objects or zero-argument factories (`recorder.sources` protocols). Threads:
one reader per device, one loop thread that also finishes the file; `stop()` only asks and
waits, so a Ctrl-C handler can call `stop()` and, on a second Ctrl-C, `abort()` (the file stays
`.partial`, recoverable). Lost devices never end a trial (the gap is recorded); a reader that
fails unexpectedly or a writer that cannot write does: the file is finished (or left partial)
and `stop()` raises. `replay()` runs the same pipeline over `ReplaySource`s on a replay clock:
virtual, as fast as possible, or paced at a multiple of real time (see `recorder.sources`,
`recorder.clock`). `taps=` are further `SyncSink`-shaped listeners of the loop (on its thread,
after the trial file; those with `on_detector_output(rows)` also get the live detector's
answers); `RecorderConfig.write_trial=False` records no file at all (a replay that
only feeds its taps).
"""

from __future__ import annotations

import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np

from recorder.channels import default_unit, unit_channels
from recorder.clock import Clock, MonotonicClock, ReplayClock
from recorder.errors import DeviceLostError, DeviceTimeoutError, RecorderConfigError, RecorderError
from recorder.fanout import BatchCallback, FanoutSink
from recorder.force import ForceSource, TcpForceSource
from recorder.ft_stream import FtForceSource, FtStream
from recorder.handlers import HandlerConfig, IntervalGapDetector, StreamHandler, StreamStats
from recorder.history import NAN6
from recorder.replaygrid import ReplayLoop
from recorder.rigfile import RigConfig
from recorder.runtime import RealtimeSettings
from recorder.sidecar import SideConsumer, SideFeed
from recorder.sources import FrameLike, ReplaySource, RobotSample, Source, TakkTileDevice, TakkTileInfo
from recorder.sync import DiagnosticEntry, SyncBatch, SyncConfig, SyncLoop
from recorder.trialsink import TrialSink
from recorder.ur import RobotGapDetector
from schemas import topics
from schemas.detection import DetectorOutputRows
from schemas.errors import TrialError
from schemas.metadata import ContactInfo, MetadataRecord, RigInfo, SoftwareInfo, TimingReport, TrialInfo
from schemas.types import message_class, schema_text
from schemas.version import slipkit_version
from schemas.vocabulary import MANEUVER_STATE_TYPE
from schemas.writer import TrialWriter, WriterConfig

log = logging.getLogger(__name__)

Factory = Callable[[], Any]


@dataclass(frozen=True, kw_only=True)
class RecorderConfig:
    """Everything a session needs besides the devices."""

    out_dir: Path
    trial: TrialInfo  # trial.trial_id names the file: OUT_DIR/<trial_id>.mcap
    rig: RigConfig = field(default_factory=RigConfig)
    sync: SyncConfig | None = None  # None: rate and mode from the rig
    writer: WriterConfig = field(default_factory=WriterConfig)
    handler: HandlerConfig = field(default_factory=HandlerConfig)
    first_data_timeout_s: float = 3.0  # both devices must deliver within this after connecting
    settle_s: float | None = None  # at stop, time for the last frames' robot brackets (max_wait)
    configuration: Mapping[str, Any] = field(default_factory=dict)  # stored in `software`
    contact: ContactInfo | None = None  # how the trial's contact is decided (the `contact` record)
    git_revision: str = ""  # of the software recording (the CLI knows it)
    detector: SideConsumer | None = None  # a live detector beside the loop (recorder.sidecar)
    detector_finish_s: float = 0.5  # at the end, time for its answers to the last windows
    # Process-wide while recording, then restored (see recorder.runtime): a finer GIL switch
    # interval than CPython's 5 ms, and the collector kept off the objects that existed at start.
    switch_interval_s: float | None = 0.0005
    freeze_gc: bool = True
    write_trial: bool = True  # False: no file is opened or written (a replay feeding its taps only)

    def __post_init__(self) -> None:
        if self.first_data_timeout_s <= 0:
            raise RecorderConfigError(f"first_data_timeout_s must be > 0, got {self.first_data_timeout_s}")
        if self.switch_interval_s is not None and not 0 < self.switch_interval_s <= 0.1:
            raise RecorderConfigError(
                f"switch_interval_s must be within (0, 0.1], got {self.switch_interval_s}"
            )
        if self.settle_s is not None and self.settle_s < 0:
            raise RecorderConfigError(f"settle_s must be >= 0, got {self.settle_s}")
        if not 0 <= self.detector_finish_s <= 10:
            raise RecorderConfigError(f"detector_finish_s must be within 0..10, got {self.detector_finish_s}")

    @property
    def path(self) -> Path:
        return Path(self.out_dir) / f"{self.trial.trial_id}.mcap"

    @property
    def sync_config(self) -> SyncConfig:
        return self.sync or SyncConfig(rate_hz=self.rig.rate_hz, mode=self.rig.sync)


@dataclass(frozen=True, kw_only=True)
class RecordingResult:
    """What `stop()` returns."""

    path: Path  # the finished .mcap, or the .partial after an abort (where it would be: `written`)
    complete: bool  # False: aborted (or the writer failed); recover the .partial
    timing: TimingReport
    messages: dict[str, int]
    written: bool = True  # False: the session wrote no file (`RecorderConfig.write_trial`)


@dataclass(frozen=True, kw_only=True)
class SessionStatus:
    """A snapshot for a live display (cheap; call it a few times a second)."""

    state: str  # "starting", "recording", "stopping", "finished", "aborted", "failed"
    elapsed_s: float
    synced: int
    pending: int
    late_ticks: int
    skipped_deadlines: int
    streams: dict[str, StreamStats]
    rates_hz: dict[str, float]  # over the last second or so: takktile, robot, sync
    last: SyncBatch | None  # the newest tick's /sync/samples (its last row is the newest)
    detector: Mapping[str, int] | None = None  # the live detector's counts (None: no detector)
    detector_failure: str | None = None  # why it stopped
    detector_last: DetectorOutputRows | None = None  # its newest answers (the last row is the newest)


class _RateMeter:
    """Rates of a few counters over a sliding window of snapshots."""

    def __init__(self, window_ns: int = 1_000_000_000) -> None:
        self._window = window_ns
        self._history: list[tuple[int, dict[str, int]]] = []

    def update(self, now_ns: int, counts: dict[str, int]) -> dict[str, float]:
        self._history.append((now_ns, counts))
        while len(self._history) > 2 and now_ns - self._history[1][0] >= self._window:
            self._history.pop(0)
        t0, c0 = self._history[0]
        dt = (now_ns - t0) / 1e9
        return {k: (v - c0.get(k, 0)) / dt if dt > 0 else 0.0 for k, v in counts.items()}


class RecordingSession:
    """Records one trial; see the module docstring."""

    def __init__(
        self,
        config: RecorderConfig,
        *,
        takktile: TakkTileDevice | Factory,
        robot: Source[RobotSample] | Factory,
        clock: Clock | None = None,
        wrench: FtStream | Callable[[], FtStream] | None = None,
        writer: TrialWriter | None = None,
        rig_info: RigInfo | None = None,
        software: SoftwareInfo | None = None,
        taps: Sequence[object] = (),
    ) -> None:
        if writer is not None and not config.write_trial:
            raise RecorderConfigError("a writer was given to a session writing no trial (write_trial=False)")
        self.config = config
        self._taps = tuple(taps)
        self._tap_answers = FanoutSink(self._taps)  # the taps that take a live detector's answers
        self._takktile_spec = takktile
        self._robot_spec = robot
        self.clock: Clock = clock or MonotonicClock()
        if config.rig.force_source == "ft300" and wrench is None:
            raise RecorderConfigError(
                "the rig's force source is ft300 but no wrist sensor was given (set [force] url)"
            )
        self._wrench_spec = wrench
        self.wrench: FtStream | None = None
        self._force: ForceSource = TcpForceSource()
        self._writer = writer
        self._rig_info = rig_info
        self._software = software
        self._sync_config = config.sync_config
        self.takktile: TakkTileDevice | None = None
        self.robot: Source[RobotSample] | None = None
        self._tk: StreamHandler[FrameLike] | None = None
        self._rb: StreamHandler[RobotSample] | None = None
        self._loop: SyncLoop | None = None
        self._sink: TrialSink | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._abort = threading.Event()
        self._done = threading.Event()
        self._state = "new"
        self._error: BaseException | None = None
        self._result: RecordingResult | None = None
        self._started_ns = 0
        self._last: SyncBatch | None = None
        self._maneuver_seq = 0
        self._maneuver_lock = threading.Lock()
        self._rates = _RateMeter()
        self._subscribers: list[queue.Queue[SyncBatch]] = []
        self._detector_subscribers: list[queue.Queue[DetectorOutputRows]] = []
        self._last_detector: DetectorOutputRows | None = None
        self._side: SideFeed | None = None  # feeds config.detector, on the loop's thread
        self.subscriber_drops = 0
        self._realtime = RealtimeSettings(
            switch_interval_s=config.switch_interval_s, freeze_gc=config.freeze_gc
        )
        self.unit: int | None = None

    # -- properties ------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The trial's final path (`.partial` while recording)."""
        return self._writer.path if self._writer is not None else self.config.path

    @property
    def writer(self) -> TrialWriter:
        if not self.config.write_trial:
            raise RecorderError("this session writes no trial file (write_trial=False)")
        if self._writer is None:
            raise RecorderError("the session has not started: call start() first")
        return self._writer

    @property
    def running(self) -> bool:
        return self._state in ("recording", "stopping")

    @property
    def failed(self) -> BaseException | None:
        """The error that ended (or is ending) the trial, if any."""
        return self._error or self._handler_failure()

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        """Connect both devices, wait for data, open the trial and start recording.

        Raises the device's error (unreachable robot, no board, ...) or TrialError (the trial
        exists); nothing is left open or on disk when it does.
        """
        if self._state != "new":
            raise RecorderError("a RecordingSession records one trial; create a new one")
        self._state = "starting"
        self._realtime.apply()
        try:
            _warm_up()  # heavy first-use work now, not while the readers stamp data
            self._connect()
            self._start_handlers()
            self._wait_first_data()
            self._open_trial()
        except BaseException:
            self._state = "failed"
            self._teardown_devices()
            self._discard_trial()
            self._realtime.restore()
            raise
        assert self._loop is not None
        self._started_ns = self.clock.now_ns()
        self._state = "recording"
        self._thread = threading.Thread(target=self._main, name="sync-loop", daemon=True)
        self._thread.start()

    def _discard_trial(self) -> None:
        """A start cut short (Ctrl-C, a device error) once the trial was opened: close it and
        remove its `.partial`, which holds no data yet."""
        writer = self._writer
        if writer is None:
            return
        try:
            writer.abort()
        except Exception as exc:
            log.warning("closing %s after a failed start: %s", writer.partial, exc)
        if writer.messages_written == 0:
            writer.partial.unlink(missing_ok=True)

    def _connect(self, *, replay: bool = False) -> None:
        takktile = self._takktile_spec() if callable(self._takktile_spec) else self._takktile_spec
        robot = self._robot_spec() if callable(self._robot_spec) else self._robot_spec
        self.takktile, self.robot = takktile, robot
        # The robot first: the TakkTile tare ends by reading fresh frames, and its reader
        # starts right after, so no frame waits in the board's pipe (it would be stamped late).
        robot.connect()
        if self._wrench_spec is not None:
            spec = self._wrench_spec
            self.wrench = spec if isinstance(spec, FtStream) else spec()
            if replay:  # pumped like the other replay sources, no reader thread
                self.wrench.driver.connect()
            elif not self.wrench.handler.running:
                self.wrench.open()
            self._force = FtForceSource(self.wrench)
        takktile.connect()

    def _start_handlers(self, *, threads: bool = True) -> None:
        assert self.takktile is not None and self.robot is not None
        info = self.takktile.info()
        rate = info.frame_rate_hz or self._sync_config.rate_hz
        self._tk = StreamHandler(
            self.takktile,
            config=self.config.handler,
            clock=self.clock,
            gap_detector=IntervalGapDetector(round(1e9 / rate)),
        )
        robot_rate = getattr(self.robot, "frequency_hz", 0.0) or None
        self._rb = StreamHandler(
            self.robot,
            config=self.config.handler,
            clock=self.clock,
            gap_detector=RobotGapDetector(robot_rate),
        )
        if threads:
            self._rb.start()  # the TakkTile's reader starts once the robot streams (_wait_first_data)

    def _wait_first_data(self) -> None:
        """Wait for the robot's first sample, then start the TakkTile reader and wait for its
        first frame. A frame sampled before the robot's first sample has no state to interpolate
        in and is not part of the trial: the reader drops it (frames are stamped at their sample
        time, a period before they arrive)."""
        assert self._tk is not None and self._rb is not None
        deadline = time.monotonic() + self.config.first_data_timeout_s
        waiting: dict[str, StreamHandler[Any]] = {"robot": self._rb, "TakkTile board": self._tk}
        while waiting and time.monotonic() < deadline:
            label, handler = next(iter(waiting.items()))
            if handler.stats().received > 0:
                del waiting[label]
                if handler is self._rb:
                    first = self._rb.latest()
                    assert first is not None
                    self._tk.start(skip_before_ns=first.value.sample_ns)
                continue
            if handler.failure is not None:
                raise RecorderError(f"the {label} reader failed: {handler.failure}") from handler.failure
            time.sleep(0.002)
        if waiting:
            names = " and ".join(waiting)
            raise DeviceTimeoutError(
                f"no data from the {names} within {self.config.first_data_timeout_s:g} s of connecting; "
                "check that it is streaming (cables, controller state)"
            )

    def _open_trial(self, replay: Callable[..., SyncLoop] | None = None) -> None:
        """Open the file and build the loop (`replay`: a `ReplayLoop` factory instead of the live loop)."""
        assert self.takktile is not None and self._tk is not None and self._rb is not None
        info = self.takktile.info()
        unit = self.config.rig.unit
        self.unit = default_unit(info.alive_map) if unit is None else unit
        channels = unit_channels(info.alive_map, self.unit)
        detector = self.config.detector
        if self.config.write_trial:
            self._open_writer(info)
        self._sink = TrialSink(self._writer) if self._writer is not None else None
        if detector is not None:
            detector.begin()
            self._side = SideFeed(detector)
            if self._sink is not None:
                self._sink.expect_detector_output()
        trial_sink = (self._sink,) if self._sink is not None else ()
        self._loop = (SyncLoop if replay is None else replay)(
            takktile=self._tk,
            robot=self._rb,
            compensate=self.takktile.compensate,
            channels=channels,
            sink=FanoutSink((*trial_sink, BatchCallback(self._remember), *self._taps)),
            clock=self.clock,
            config=self._sync_config,
            force=self._force,
            other_streams=self._extra_handlers(),
        )
        if self.wrench is not None:  # readings from before the trial (the tare) are not part of it
            before = self.wrench.handler.drain()
            if isinstance(self._force, FtForceSource):
                self._force.remember(before)
            self.wrench.handler.begin_anew()

    def _open_writer(self, info: TakkTileInfo) -> None:
        assert self.takktile is not None
        detector = self.config.detector
        if self._writer is None:
            records: list[MetadataRecord] = [r for r in (self.config.contact,) if r is not None]
            if detector is not None:
                records.append(detector.record())
            self._writer = TrialWriter(
                self.config.path,
                trial=self.config.trial,
                rig=self._rig_info or self._build_rig_info(info),
                calibration=self.takktile.calibration(),
                software=self._software or self._build_software(),
                records=records,
                config=self.config.writer,
            )
        self._writer.open()
        for topic in (
            topics.TAKKTILE_RAW,
            topics.TAKKTILE_PRESSURE,
            topics.ROBOT_STATE,
            topics.SYNC_SAMPLE,
            topics.DIAGNOSTICS,
            *((topics.FT_WRENCH,) if self.wrench is not None else ()),
            *((topics.DETECTOR_OUTPUT,) if detector is not None else ()),
        ):
            self._writer.register_topic(topic, topics.TOPIC_TYPES[topic])  # no first-write stall

    def _build_rig_info(self, info: TakkTileInfo) -> RigInfo:
        rig = self.config.rig
        robot = self.robot
        return RigInfo(
            takktile_url=info.url,
            takktile_serial=info.serial,
            takktile_firmware=info.firmware,
            alive_map=info.alive_map,
            unit=self.unit or 0,
            robot_url=str(getattr(robot, "url", rig.robot_url)),
            controller_version=str(getattr(robot, "controller_version", "")),
            rtde_frequency_hz=float(getattr(robot, "frequency_hz", 0.0)),
            tcp_offset=rig.tcp_offset,
            sensor_to_tcp=rig.sensor_to_tcp,
            force_source=self._force.name,
            **self._wrench_info(),
            frame_rate_hz=self._sync_config.rate_hz,
            takktile_sample_delay_ns=info.sample_delay_ns,
        )

    def _extra_handlers(self) -> tuple[StreamHandler[Any], ...]:
        return (self.wrench.handler,) if self.wrench is not None else ()

    def _wrench_info(self) -> dict[str, Any]:
        ft = self.wrench
        if ft is None:
            return {}
        info = getattr(ft.driver, "info", None)
        described = info() if callable(info) else None
        sensor = " ".join(str(getattr(described, k, "")) for k in ("firmware", "serial")).strip()
        m = ft.mount
        return {
            "force_url": ft.url,
            "force_sensor": sensor,
            "force_mount_rotation": m.rotation,
            "force_tip_m": m.tip_m,
            "force_tool_mass_kg": m.tool_mass_kg,
            "force_tool_cog_m": m.tool_cog_m,
        }

    def _build_software(self) -> SoftwareInfo:
        sync = self._sync_config
        configuration: dict[str, Any] = {
            "rig": self.config.rig.to_dict(),
            "sync": {
                "mode": sync.mode,
                "rate_hz": sync.rate_hz,
                "max_wait_ns": sync.max_wait_ns,
                "max_bracket_ns": sync.max_bracket_ns,
                "max_robot_age_ns": sync.max_robot_age_ns,
            },
            **self.config.configuration,
        }
        return SoftwareInfo(
            slipkit_version=slipkit_version(),
            git_revision=self.config.git_revision,
            python=sys.version.split()[0],
            configuration=configuration,
        )

    def _remember(self, batch: SyncBatch) -> None:
        self._last = batch
        for q in self._subscribers:
            try:
                q.put_nowait(batch)
            except queue.Full:  # a slow consumer loses samples; the loop never waits
                self.subscriber_drops += len(batch)
        if self._side is not None:
            self._detector_output(*self._side.tick(batch))

    def _detector_output(self, rows: DetectorOutputRows | None, entries: Sequence[DiagnosticEntry]) -> None:
        """A live detector's answers and news: into the trial (the loop's thread, its one writer;
        none when the session writes no file) and to the detector's subscribers."""
        assert self._side is not None
        stamp, sink = self._side.last_stamp_ns, self._sink
        if entries and sink is not None:
            sink.on_diagnostics(stamp, entries)
        if rows is None or len(rows) == 0:
            return
        if sink is not None:
            sink.add_detector_output(rows, stamp)
        self._last_detector = rows
        self._tap_answers.on_detector_output(rows)
        for q in self._detector_subscribers:
            try:
                q.put_nowait(rows)
            except queue.Full:  # like the sample subscribers: the loop never waits
                self.subscriber_drops += len(rows)

    def subscribe_detector(self, maxsize: int = 512) -> queue.Queue[DetectorOutputRows]:
        """A bounded queue receiving the live detector's answers as they are written (one
        `DetectorOutputRows` per tick that had any); full, it drops them like `subscribe`."""
        q: queue.Queue[DetectorOutputRows] = queue.Queue(maxsize=maxsize)
        self._detector_subscribers.append(q)
        return q

    def subscribe(self, maxsize: int = 512) -> queue.Queue[SyncBatch]:
        """A bounded queue receiving every sync sample, one `SyncBatch` per tick (for a live view
        on its own thread; `maxsize` counts batches).

        The loop never blocks on it: when it is full, batches are dropped (`subscriber_drops`
        counts their samples). Subscribe before `start()` (or accept missing the first samples).
        """
        q: queue.Queue[SyncBatch] = queue.Queue(maxsize=maxsize)
        self._subscribers.append(q)
        return q

    # -- the loop thread -------------------------------------------------------------------
    def _should_stop(self) -> bool:
        return self._stop.is_set() or self._handler_failure() is not None

    def _handler_failure(self) -> BaseException | None:
        for handler in (self._tk, self._rb, *self._extra_handlers()):
            if handler is not None and handler.failure is not None:
                return handler.failure
        return None

    def _main(self) -> None:
        loop = self._loop
        assert loop is not None
        try:
            loop.run(self._should_stop)
            self._state = "stopping"
            if not self._abort.is_set():
                self._settle(loop)
        except BaseException as exc:
            if isinstance(exc, TrialError):  # the file cannot be written (disk full): stop() says so
                log.debug("the recording loop stopped: %s", exc, exc_info=True)
            else:
                log.exception("the recording loop failed")
            self._error = exc
        finally:
            self._finish(loop)

    def _settle(self, loop: SyncLoop) -> None:
        """Stop taking frames, then give the robot time to deliver the last brackets."""
        assert self._tk is not None
        self._tk.stop()
        settle_s = self.config.settle_s
        settle_ns = self._sync_config.max_wait_ns if settle_s is None else round(settle_s * 1e9)
        deadline = self.clock.now_ns() + settle_ns
        ticks = loop.counters.ticks
        loop.run(
            lambda: (
                self._abort.is_set()
                or (loop.counters.ticks > ticks and loop.pending == 0)
                or self.clock.now_ns() >= deadline
            )
        )

    def _finish(self, loop: SyncLoop) -> None:
        self._stop_handlers()
        try:
            if self._error is None and not self._abort.is_set():
                loop.finish()
                if self._side is not None:  # its answers to the last windows, then its summary
                    self._side.last_stamp_ns = self._side.last_stamp_ns or self.clock.now_ns()
                    self._detector_output(*self._side.finish(self.config.detector_finish_s))
        except BaseException as exc:
            self._error = exc
        if self._sink is not None and not self._abort.is_set():
            try:  # after a failed tick, what waits in the sink still goes into the file
                self._sink.flush()
            except BaseException as exc:
                self._error = self._error or exc
        timing = self._timing_report(loop)
        path, complete = self._close_file(timing) if self.config.write_trial else (self.path, True)
        self._teardown_devices()
        self._realtime.restore()
        counts = dict(self._sink.counts) if self._sink is not None else {}
        self._result = RecordingResult(
            path=path, complete=complete, timing=timing, messages=counts, written=self.config.write_trial
        )
        self._state = "aborted" if self._abort.is_set() else ("failed" if self.failed else "finished")
        self._done.set()

    def _close_file(self, timing: TimingReport) -> tuple[Path, bool]:
        """Finish the trial file (or leave it partial after an abort or a write failure)."""
        writer = self.writer
        try:
            if self._abort.is_set() or isinstance(self._error, TrialError):
                return writer.abort(), False
            writer.set_timing(timing)
            return writer.finish(), True
        except BaseException as exc:
            self._error = self._error or exc
            return writer.partial, False

    def _timing_report(self, loop: SyncLoop) -> TimingReport:
        streams = [h.stats() for h in (self._tk, self._rb, *self._extra_handlers()) if h is not None]
        return loop.timing.report(streams)

    def _stop_handlers(self) -> None:
        for handler in (self._tk, self._rb, *self._extra_handlers()):
            if handler is not None:
                handler.stop()

    def _teardown_devices(self) -> None:
        self._stop_handlers()
        if self.wrench is not None:
            self.wrench.close()
        for device in (self.takktile, self.robot):
            if device is None:
                continue
            try:
                device.close()
            except Exception as exc:  # closing a lost device may fail; nothing to do about it
                log.debug("closing %s failed: %s", device.name, exc)

    # -- stopping --------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Ask the loop to finish the trial (returns at once; `wait()` or `stop()` for the end)."""
        self._stop.set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait until the trial is finished (or aborted); True when it is."""
        return self._done.wait(timeout_s)

    def stop(self, timeout_s: float = 30.0) -> RecordingResult:
        """Finish the trial and return where it is; raises if the trial ended in an error."""
        if self._state == "new":
            raise RecorderError("the session was never started")
        self.request_stop()
        if self._thread is not None and not self._done.wait(timeout_s):
            raise RecorderError(f"the recording loop did not finish within {timeout_s:g} s")
        return self._outcome()

    def abort(self, timeout_s: float = 10.0) -> RecordingResult:
        """Stop without finishing: the `.partial` stays for `slipkit recover` (unless finishing
        had already begun, in which case the trial is complete)."""
        self._abort.set()
        self._stop.set()
        if self._thread is not None:
            self._done.wait(timeout_s)
        if self._result is None:
            raise RecorderError("the recording loop did not stop in time; the .partial file is recoverable")
        return self._result

    def _outcome(self) -> RecordingResult:
        assert self._result is not None
        error = self.failed
        if error is not None:
            where = f"the data so far is in {self._result.path}"
            if isinstance(error, TrialError) and not self._result.complete:
                # A write failed (disk full): say once how to get the data back.
                hint = f"the data so far is recoverable with `slipkit recover {self._result.path}`"
                message = str(error) if "slipkit recover" in str(error) else f"{error}; {hint}"
                raise type(error)(message) from error
            if isinstance(error, RecorderError | TrialError):
                raise type(error)(f"{error} ({where})") from error
            raise RecorderError(f"recording stopped by an unexpected error: {error!r} ({where})") from error
        return self._result

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._state in ("recording", "stopping"):
            if exc is not None:
                self.request_stop()
                self.wait(30.0)
            else:
                self.stop()

    # -- while recording -------------------------------------------------------------------
    def latest_robot(self, max_age_ns: int | None = None) -> RobotSample | None:
        """The newest robot sample, if young enough; with a wrist sensor, its newest reading at the
        fingertip (base frame) in place of the controller's force."""
        if self._rb is None:
            return None
        item = self._rb.latest(max_age_ns)
        if item is None:
            return None
        if self.wrench is None:
            return item.value
        try:
            wrench = self.wrench.wrench(item.value.tcp_pose)
        except DeviceLostError:  # no fresh reading: no force, rather than a stale one
            wrench = NAN6
        return replace(item.value, tcp_force=wrench)

    def write(self, topic: str, message: object, stamp_ns: int | None = None) -> None:
        """Write any message on any topic (thread-safe); stamped now unless `stamp_ns` is given."""
        if not self.running:
            raise RecorderError(f"cannot write {topic}: the session is not recording")
        self.writer.write(topic, message, self.clock.now_ns() if stamp_ns is None else stamp_ns)

    def write_maneuver_state(
        self,
        *,
        phase: int,
        stroke_index: int = -1,
        stroke_direction_rad: float = math.nan,
        commanded_twist: Sequence[float] = (0.0,) * 6,
        target_force_n: float = math.nan,
        measured_force_n: float = math.nan,
        stamp_ns: int | None = None,
    ) -> None:
        """One `/maneuver/state` message (phase: ManeuverState.PHASE_* constants)."""
        if len(commanded_twist) != 6:
            raise RecorderConfigError(f"commanded_twist must have 6 values, got {len(commanded_twist)}")
        stamp = self.clock.now_ns() if stamp_ns is None else stamp_ns
        with self._maneuver_lock:
            seq = self._maneuver_seq
            self._maneuver_seq += 1
        msg = message_class(MANEUVER_STATE_TYPE)(
            header=self.writer.header(stamp),
            seq=seq,
            stamp_ns=stamp,
            phase=phase,
            stroke_index=stroke_index,
            stroke_direction_rad=stroke_direction_rad,
            commanded_twist=np.asarray(commanded_twist, dtype=np.float64),
            target_force_n=target_force_n,
            measured_force_n=measured_force_n,
        )
        self.write(topics.MANEUVER_STATE, msg, stamp)

    def status(self) -> SessionStatus:
        """A snapshot of counters and the newest sample."""
        loop = self._loop
        streams = {h.name: h.stats() for h in (self._tk, self._rb, *self._extra_handlers()) if h is not None}
        now = self.clock.now_ns()
        counts = {name: s.received for name, s in streams.items()}
        counts["sync"] = loop.counters.synced if loop is not None else 0
        return SessionStatus(
            state=self._state,
            elapsed_s=(now - self._started_ns) / 1e9 if self._started_ns else 0.0,
            synced=counts["sync"],
            pending=loop.pending if loop is not None else 0,
            late_ticks=loop.counters.late_ticks if loop is not None else 0,
            skipped_deadlines=loop.counters.skipped_deadlines if loop is not None else 0,
            streams=streams,
            rates_hz=self._rates.update(now, counts),
            last=self._last,
            **self._detector_status(),
        )

    def _detector_status(self) -> dict[str, Any]:
        detector = self.config.detector
        if detector is None:
            return {}
        return {
            "detector": dict(detector.counters()),
            "detector_failure": detector.failure,
            "detector_last": self._last_detector,
        }

    # -- replay ----------------------------------------------------------------------------
    def replay(self, progress: Callable[[int], None] | None = None) -> RecordingResult:
        """Run the pipeline over replay sources on the session's replay clock.

        Both devices must be `ReplaySource`s (the TakkTile one also a `TakkTileDevice`); the
        session's clock must be a `recorder.clock.ReplayClock`. Returns when both sources are
        exhausted and every frame is synced, or after `request_stop()` (from another thread: the
        frames delivered so far are synced); `progress(synced)` is called after every tick.

        On a `VirtualClock` (as fast as possible) it ticks once per `SyncConfig.replay_tick_ns`
        of recorded time (frames wait for their later bracket at most `max_wait_ns` live; a
        replay has every sample to hand, so waiting longer costs nothing). On a paced clock it
        ticks every period, as live, with the interpreter set for real time as `start()` does.
        """
        if self._state != "new":
            raise RecorderError("a RecordingSession records one trial; create a new one")
        clock = self.clock
        if not isinstance(clock, ReplayClock):
            raise RecorderConfigError(
                "replay() needs the session built with a replay clock: VirtualClock() or PacedClock(rate)"
            )
        self._state = "starting"
        self._connect(replay=True)
        self._start_handlers(threads=False)
        tk, rb = self._tk, self._rb
        assert tk is not None and rb is not None
        handlers: tuple[StreamHandler[Any], ...] = (tk, rb, *self._extra_handlers())  # and a wrist sensor
        for handler in handlers:
            clock.add_listener(handler.pump)
        sources = tuple(h.source for h in handlers)
        if not all(isinstance(src, ReplaySource) for src in sources):
            raise RecorderConfigError("replay() needs ReplaySource devices (see recorder.sources)")
        starts = [
            t for src in sources if isinstance(src, ReplaySource) if (t := src.peek_receive_ns()) is not None
        ]
        t0 = min(starts) if starts else clock.now_ns()
        stride = 1 if clock.paced else self._sync_config.replay_stride
        last_data_ns = _last_receive_ns(sources)
        self._open_trial(lambda **loop: ReplayLoop(stride=stride, last_data_ns=last_data_ns, **loop))
        loop = self._loop
        assert loop is not None
        self._started_ns = t0
        self._state = "recording"
        if clock.paced:
            self._realtime.apply()  # restored by _finish
        clock.advance_to(t0)  # last: a paced clock starts running from here
        loop.start(t0)

        def done() -> bool:
            if progress is not None:
                progress(loop.counters.synced)
            return self._stop.is_set() or (all(h.exhausted for h in handlers) and loop.counters.ticks > 0)

        try:
            loop.run(done)
        except BaseException as exc:
            self._error = exc
        self._finish(loop)
        return self._outcome()


def _last_receive_ns(sources: Sequence[object]) -> int | None:
    """The last sample's receive time over replay sources (None when they hold none)."""
    ends = [t for src in sources if isinstance(src, ReplaySource) if (t := src.last_receive_ns()) is not None]
    return max(ends) if ends else None


def _warm_up() -> None:
    """Build the typestore and the schema texts of the recorded topics (~0.1 s of CPU)."""
    for typename in topics.TOPIC_TYPES.values():
        schema_text(typename)
