"""SyncLoop: the 100 Hz synchronising loop, one `/sync/sample` per TakkTile frame.

Each tick runs at an absolute deadline `t0 + k·period` (never `sleep(period − dt)`, so lateness
cannot accumulate) on an injected `Clock`: tests assert the exact schedule with a fake clock, a
replay runs it as fast as possible on a `VirtualClock` (`recorder.replaygrid.ReplayLoop`, which
ticks more coarsely with the same results). A tick drains both handlers, hands its robot samples
and frames to the sink (the raw streams), and resolves its pending frames together, as arrays (a
live tick has one or two), into sync samples with the robot state *at the frame's time*:

* `interpolate` (default): between the robot samples bracketing the frame time (by their
  controller time mapped onto the host clock): position, twist and wrench linearly, orientation
  by slerp. When the later bracket has not arrived yet, the frame waits for a later tick,
  at most `max_wait_ns` after its receive time (and not at all while the robot is lost); then it
  falls back to the last sample before it, and `robot_skew_ns` says how stale that is;
* `last`: the newest robot sample *received* at or before the frame (the thesis's behaviour).

Frames are resolved in order, each exactly once. Overruns skip deadlines (counted) rather than
bunching ticks. Diagnostics (handler events, late ticks, fallbacks) go to the sink as plain data.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from recorder.clock import Clock
from recorder.force import ForceSource, TcpForceSource
from recorder.handlers import Stamped, StreamEvent, StreamHandler, StreamStats
from recorder.history import I64, NAN6, RobotHistory, RobotRows
from recorder.interp import FloatRows
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.syncconfig import SYNC_MODES, SyncConfig, SyncMode
from recorder.timing import TimingCollector
from recorder.wrench import WrenchSample

__all__ = [
    "NAN6",
    "SYNC_MODES",
    "DiagnosticEntry",
    "RobotHistory",
    "RobotRows",
    "SyncBatch",
    "SyncConfig",
    "SyncLoop",
    "SyncMode",
    "SyncSink",
]


# diagnostic_msgs/DiagnosticStatus levels
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


@dataclass(frozen=True, slots=True, kw_only=True)
class SyncBatch:
    """Consecutive `/sync/sample`s as columns: a frame's unit channels and the robot state at its
    time, one row per frame (a live tick emits one or two, a replay tick ~100)."""

    seq: I64
    takktile_seq: I64
    stamp_ns: I64
    mode: SyncMode
    robot: RobotRows
    pressure_kpa: FloatRows  # (n, 6) unit channels
    pressure_zeroed_kpa: FloatRows
    pressure_zeroed_counts: FloatRows
    temperature_c: FloatRows

    def __len__(self) -> int:
        return int(self.seq.size)

    @staticmethod
    def joined(batches: Sequence[SyncBatch]) -> SyncBatch:
        """Consecutive batches of one loop as one (the batch itself when there is one)."""
        if len(batches) == 1:
            return batches[0]
        cat = np.concatenate
        robots = [b.robot for b in batches]
        robot = RobotRows(
            valid=cat([r.valid for r in robots]),
            seq=cat([r.seq for r in robots]),
            age_ns=cat([r.age_ns for r in robots]),
            skew_ns=cat([r.skew_ns for r in robots]),
            bracketed=cat([r.bracketed for r in robots]),
            tcp_pose=cat([r.tcp_pose for r in robots]),
            tcp_speed=cat([r.tcp_speed for r in robots]),
            tcp_force=cat([r.tcp_force for r in robots]),
        )
        return SyncBatch(
            seq=cat([b.seq for b in batches]),
            takktile_seq=cat([b.takktile_seq for b in batches]),
            stamp_ns=cat([b.stamp_ns for b in batches]),
            mode=batches[0].mode,
            robot=robot,
            pressure_kpa=cat([b.pressure_kpa for b in batches]),
            pressure_zeroed_kpa=cat([b.pressure_zeroed_kpa for b in batches]),
            pressure_zeroed_counts=cat([b.pressure_zeroed_counts for b in batches]),
            temperature_c=cat([b.temperature_c for b in batches]),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class DiagnosticEntry:
    """One diagnostic_msgs/DiagnosticStatus, as plain data."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...] = ()


class SyncSink(Protocol):
    """Where the loop's output goes (the session writes it to the trial file); each `on_*` is
    called once per tick with what the tick has (never with nothing), then `end_tick` (always;
    `final` on the loop's last tick, after which nothing more comes)."""

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None: ...

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None: ...

    def on_sync_batch(self, batch: SyncBatch) -> None: ...

    def on_diagnostics(self, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None: ...

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None: ...

    def end_tick(self, now_ns: int, *, final: bool = False) -> None: ...


@dataclass
class LoopCounters:
    """What the loop itself counts (handlers count the rest)."""

    ticks: int = 0
    late_ticks: int = 0
    skipped_deadlines: int = 0
    synced: int = 0
    held: int = 0  # synced without an interpolation bracket
    invalid: int = 0  # synced with robot_valid = false
    frames: int = 0
    robot_samples: int = 0
    extra: dict[str, int] = field(default_factory=dict)


class SyncLoop:
    """Drains the handlers on an absolute schedule and emits one sync sample per frame.

    It ticks every period (live); `recorder.replaygrid.ReplayLoop` ticks a replay more coarsely
    with the same results.
    """

    def __init__(
        self,
        *,
        takktile: StreamHandler[FrameLike],
        robot: StreamHandler[RobotSample],
        compensate: Callable[[FrameLike], Compensated],
        channels: Sequence[int | None],
        sink: SyncSink,
        clock: Clock,
        config: SyncConfig | None = None,
        force: ForceSource | None = None,
        other_streams: Sequence[StreamHandler[Any]] = (),
    ) -> None:
        if len(channels) != 6:
            raise ValueError(f"a unit has 6 channels, got {len(channels)}")
        self.config = config or SyncConfig()
        self.takktile = takktile
        self.robot = robot
        self._compensate = compensate
        self._channels = np.array([0 if i is None else i for i in channels], dtype=np.intp)
        self._dead = np.array([i is None for i in channels], dtype=np.bool_)
        self._any_dead = bool(self._dead.any())
        self.sink = sink
        self.clock = clock
        self._force = force or TcpForceSource()
        self.other_streams = tuple(other_streams)  # in /diagnostics beside the two synced streams
        self._replace_force = not isinstance(self._force, TcpForceSource)
        # Robot samples waiting for the force source's readings to pass their time.
        self._held: deque[Stamped[RobotSample]] = deque()
        self.period_ns = self.config.period_ns
        self.history = RobotHistory(self.config)
        self.timing = TimingCollector(self.period_ns)
        self.counters = LoopCounters()
        self._pending: deque[tuple[Stamped[FrameLike], Compensated]] = deque()
        self._seq = 0
        self._t0_ns: int | None = None
        self._k = 0
        self._last_summary_ns: int | None = None

    @property
    def pending(self) -> int:
        """Frames received but not yet synced."""
        return len(self._pending)

    @property
    def t0_ns(self) -> int | None:
        return self._t0_ns

    def deadline_ns(self, k: int) -> int:
        """The k-th deadline of the schedule (after `start`)."""
        if self._t0_ns is None:
            raise RuntimeError("the loop has not started")
        return self._t0_ns + k * self.period_ns

    def start(self, t0_ns: int | None = None) -> None:
        """Fix the schedule origin (now, by default)."""
        self._t0_ns = self.clock.now_ns() if t0_ns is None else t0_ns
        self._k = 0

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Tick on the schedule until `should_stop()` (checked before each tick); resumable."""
        if self._t0_ns is None:
            self.start()
        while not should_stop():
            self.step()

    def step(self) -> None:
        """Sleep to the next deadline and run one tick."""
        deadline = self.deadline_ns(self._k)
        self.clock.sleep_until(deadline)
        wake = self.clock.now_ns()
        self.tick(deadline_ns=deadline, wake_ns=wake)
        end = self.clock.now_ns()
        self._k = self._next_k(self._k)
        if end > self.deadline_ns(self._k):  # overran: skip the deadlines already passed
            assert self._t0_ns is not None
            k_next = (end - self._t0_ns) // self.period_ns + 1
            skipped = k_next - self._k
            self._k = k_next
            self.counters.skipped_deadlines += skipped
            self.timing.skipped(skipped)

    def _next_k(self, k: int) -> int:
        """The deadline after deadline `k` (live: the next one)."""
        return k + 1

    def tick(self, *, deadline_ns: int, wake_ns: int, final: bool = False) -> None:
        """One tick's work (public for tests): drain, write raw streams, sync, diagnostics."""
        clock = self.clock
        self._drain_robot(wake_ns, final=final)
        t1 = clock.now_ns()
        self._drain_frames()
        t2 = clock.now_ns()
        if self._pending:
            self._resolve(t2, final=final)
        t3 = clock.now_ns()
        late = wake_ns - deadline_ns > self.config.late_tick_ns
        self.counters.ticks += 1
        if late:
            self.counters.late_ticks += 1
        self._diagnostics(t3)
        t4 = clock.now_ns()
        self.sink.end_tick(t4, final=final)
        end = clock.now_ns()
        stages = {
            "robot": t1 - wake_ns,
            "frames": t2 - t1,
            "sync": t3 - t2,
            "diagnostics": t4 - t3,
            "write": end - t4,
        }
        self.timing.tick(
            deadline_ns=deadline_ns,
            wake_ns=wake_ns,
            end_ns=end,
            stages=stages,
            late_ns=self.config.late_tick_ns,
        )
        self.history.trim(end - self.config.history_ns)

    def finish(self) -> None:
        """Final tick: drain whatever is left and sync every pending frame without waiting."""
        now = self.clock.now_ns()
        self.tick(deadline_ns=now, wake_ns=now, final=True)

    # -- stages ----------------------------------------------------------------------------
    def _drain_robot(self, now_ns: int, *, final: bool = False) -> None:
        drained = self.robot.drain()
        if drained:
            self.sink.on_robots(drained)  # /robot/state: the controller's own values, as received
        self.counters.robot_samples += len(drained)
        if not self._replace_force:
            self.history.add(drained)
            return
        readings = self._force.pull()
        if readings:
            self.sink.on_wrenches(readings)
        self._held.extend(drained)
        known = self._force.known_until_ns()
        give_up = now_ns - self.config.max_wait_ns  # a silent sensor: NaN wrench, not a stall
        ready = []
        while self._held:
            item = self._held[0]
            t = item.value.sample_ns
            if not final and (known is None or t > known) and item.receive_ns > give_up:
                break
            self._held.popleft()
            wrench = self._force.wrench(item.value)
            ready.append(
                Stamped(item.seq, item.receive_ns, dataclasses.replace(item.value, tcp_force=wrench))
            )
        self.history.add(ready)

    def _drain_frames(self) -> None:
        drained = self.takktile.drain()
        if not drained:
            return
        compensated = [self._compensate(item.value) for item in drained]
        self.sink.on_frames(drained, compensated)
        self._pending.extend(zip(drained, compensated, strict=True))
        self.counters.frames += len(drained)

    def _resolve(self, now_ns: int, *, final: bool) -> None:
        """Sync the pending frames whose robot state is known now (a frame waits for its later
        bracket at most `max_wait_ns` after its time, and not at all while the robot is lost)."""
        t = self._pending_times()
        if final or not self.robot.connected:
            may_wait = np.zeros(t.size, dtype=np.bool_)
        else:
            may_wait = now_ns - t < self.config.max_wait_ns
        self._emit(t, self.history.resolve(t, self.config.mode, may_wait))

    def _pending_times(self) -> I64:
        """The pending frames' sample times: where the robot state is wanted."""
        return np.fromiter(
            (item.value.sample_ns for item, _ in self._pending), dtype=np.int64, count=len(self._pending)
        )

    def _emit(self, t: I64, robot: RobotRows) -> None:
        """Emit the first `len(robot)` pending frames (at times `t`) as one batch."""
        k = len(robot)
        if k == 0:
            return
        pending = self._pending
        done = [pending.popleft() for _ in range(k)]
        # (k, 4, n): the four per-barometer quantities of each frame, then the unit's channels
        values = np.array(
            [
                (c.pressure_kpa, c.pressure_zeroed_kpa, c.pressure_zeroed_counts, c.temperature_c)
                for _, c in done
            ],
            dtype=np.float64,
        )[:, :, self._channels]
        if self._any_dead:
            values[:, :, self._dead] = math.nan
        batch = SyncBatch(
            seq=np.arange(self._seq, self._seq + k, dtype=np.int64),
            takktile_seq=np.fromiter((item.seq for item, _ in done), dtype=np.int64, count=k),
            stamp_ns=t[:k],
            mode=self.config.mode,
            robot=robot,
            pressure_kpa=values[:, 0],
            pressure_zeroed_kpa=values[:, 1],
            pressure_zeroed_counts=values[:, 2],
            temperature_c=values[:, 3],
        )
        self._seq += k
        c = self.counters
        c.synced += k
        c.held += k - int(np.count_nonzero(robot.bracketed))
        c.invalid += k - int(np.count_nonzero(robot.valid))
        self.timing.samples_many(batch.stamp_ns, robot.skew_ns)
        self.sink.on_sync_batch(batch)

    # -- diagnostics -----------------------------------------------------------------------
    def _diagnostics(self, now_ns: int) -> None:
        events = self.takktile.take_events() + self.robot.take_events()
        for stream in self.other_streams:
            events += stream.take_events()
        entries = [_event_entry(e) for e in events]
        due = (
            self._last_summary_ns is None
            or now_ns - self._last_summary_ns >= self.config.diagnostics_period_ns
        )
        if due:
            self._last_summary_ns = now_ns
            entries.extend(self.summary())
        if entries:
            self.sink.on_diagnostics(now_ns, entries)

    def summary(self) -> list[DiagnosticEntry]:
        """The periodic status of both streams and of the loop."""
        stats = [self.takktile.stats(), self.robot.stats(), *(h.stats() for h in self.other_streams)]
        entries = [_stream_entry(s) for s in stats]
        c = self.counters
        level = LEVEL_WARN if c.late_ticks or c.skipped_deadlines else LEVEL_OK
        values = {
            "ticks": c.ticks,
            "late_ticks": c.late_ticks,
            "skipped_deadlines": c.skipped_deadlines,
            "synced": c.synced,
            "pending": self.pending,
            "held": c.held,
            "invalid": c.invalid,
        }
        entries.append(
            DiagnosticEntry(
                name="slipkit/recorder/sync",
                level=level,
                message=f"{c.late_ticks} late ticks, {c.skipped_deadlines} skipped deadlines",
                values=tuple((k, str(v)) for k, v in values.items()),
            )
        )
        return entries


def _event_entry(event: StreamEvent) -> DiagnosticEntry:
    level = LEVEL_ERROR if event.kind in ("lost", "failed") else LEVEL_WARN
    if event.kind == "reconnected":
        level = LEVEL_OK
    return DiagnosticEntry(
        name=f"slipkit/recorder/{event.stream}",
        level=level,
        message=event.message,
        values=(
            ("event", event.kind),
            ("count", str(event.count)),
            ("stamp_ns", str(event.stamp_ns)),
        ),
    )


def _stream_entry(s: StreamStats) -> DiagnosticEntry:
    level = LEVEL_OK if s.connected else LEVEL_ERROR
    values = {
        "received": s.received,
        "dropped": s.dropped,
        "missed": s.missed,
        "gaps": s.gaps,
        "losses": s.losses,
        "reconnects": s.reconnects,
        "connected": s.connected,
    }
    message = "ok" if s.connected else "device lost; reconnecting"
    return DiagnosticEntry(
        name=f"slipkit/recorder/{s.name}",
        level=level,
        message=message,
        values=tuple((k, str(v)) for k, v in values.items()),
    )
