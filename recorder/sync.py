"""SyncLoop: the 100 Hz synchronising loop, one `/sync/sample` per TakkTile frame.

Each tick runs at an absolute deadline `t0 + k·period` (never `sleep(period − dt)`, so lateness
cannot accumulate) on an injected `Clock`: tests assert the exact schedule with a fake clock, a
replay runs it as fast as possible on a `VirtualClock`. A tick drains both handlers, hands every
robot sample and every frame to the sink (the raw streams), and resolves pending frames into
sync samples with the robot state *at the frame's time* (its host receive time):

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

import bisect
import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from recorder.clock import Clock
from recorder.force import ForceSource, TcpForceSource
from recorder.handlers import Stamped, StreamEvent, StreamHandler, StreamStats
from recorder.interp import (
    FloatRows,
    Vector6,
    fraction,
    interpolate_pose,
    interpolate_poses,
    lerp6,
    lerp_rows,
)
from recorder.sources import Compensated, FloatArray, FrameLike, RobotSample
from recorder.timing import TimingCollector

SyncMode = Literal["interpolate", "last"]
SYNC_MODES: tuple[SyncMode, ...] = ("interpolate", "last")
NAN6: Vector6 = (math.nan,) * 6
# From this many pending frames a tick resolves them with numpy (a replay's ~50); below it the
# per-frame path is cheaper than numpy's fixed costs (live, 1-2 frames a tick).
BATCH_MIN_FRAMES = 16

I64 = npt.NDArray[np.int64]
Bools = npt.NDArray[np.bool_]

# diagnostic_msgs/DiagnosticStatus levels
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


@dataclass(frozen=True, kw_only=True)
class SyncConfig:
    """The loop's rate and synchronisation policy."""

    rate_hz: float = 100.0
    mode: SyncMode = "interpolate"
    max_wait_ns: int = 40_000_000  # a frame waits at most this long for its later robot bracket
    max_bracket_ns: int = 50_000_000  # brackets further apart span a gap: not interpolated
    max_robot_age_ns: int = 100_000_000  # older robot data is flagged robot_valid = false
    late_tick_ns: int = 2_000_000  # a tick waking later than this after its deadline is late
    history_ns: int = 2_000_000_000  # robot samples kept for interpolation
    diagnostics_period_ns: int = 1_000_000_000  # summary rate of /diagnostics
    # A replay ticks once per this much recorded time: offline, waiting for data costs nothing,
    # and a tick's fixed cost is then shared by ~100 frames (see `SyncLoop.run(stride=...)`).
    replay_tick_ns: int = 1_000_000_000

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"rate_hz must be within (0, 1000] Hz, got {self.rate_hz}")
        if self.mode not in SYNC_MODES:
            raise ValueError(f"sync mode must be one of {', '.join(SYNC_MODES)}, got {self.mode!r}")
        for name in (
            "max_wait_ns",
            "max_bracket_ns",
            "max_robot_age_ns",
            "late_tick_ns",
            "history_ns",
            "diagnostics_period_ns",
            "replay_tick_ns",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)

    @property
    def replay_stride(self) -> int:
        """Deadlines per replay tick."""
        return max(1, self.replay_tick_ns // self.period_ns)


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotAt:
    """The robot state attributed to one frame."""

    valid: bool
    seq: int  # the latest robot sample at or before the frame time (the one used, in `last`)
    age_ns: int  # frame time − that sample's time (>= 0)
    skew_ns: int  # frame time − the time the values represent (0 when interpolated)
    bracketed: bool
    tcp_pose: Vector6
    tcp_speed: Vector6
    tcp_force: Vector6


NO_ROBOT = RobotAt(
    valid=False,
    seq=0,
    age_ns=0,
    skew_ns=0,
    bracketed=False,
    tcp_pose=NAN6,
    tcp_speed=NAN6,
    tcp_force=NAN6,
)


@dataclass(frozen=True, slots=True, kw_only=True)
class SyncResult:
    """One `/sync/sample`: a frame's unit channels and the robot state at its time."""

    seq: int
    takktile_seq: int
    stamp_ns: int
    mode: SyncMode
    robot: RobotAt
    pressure_kpa: tuple[float, ...]
    pressure_zeroed_kpa: tuple[float, ...]
    pressure_zeroed_counts: tuple[float, ...]
    temperature_c: tuple[float, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotRows:
    """`RobotAt` of many frames, as columns."""

    valid: Bools
    seq: I64
    age_ns: I64
    skew_ns: I64
    bracketed: Bools
    tcp_pose: FloatRows  # (n, 6)
    tcp_speed: FloatRows
    tcp_force: FloatRows

    def at(self, i: int) -> RobotAt:
        return RobotAt(
            valid=bool(self.valid[i]),
            seq=int(self.seq[i]),
            age_ns=int(self.age_ns[i]),
            skew_ns=int(self.skew_ns[i]),
            bracketed=bool(self.bracketed[i]),
            tcp_pose=_v6(self.tcp_pose[i]),
            tcp_speed=_v6(self.tcp_speed[i]),
            tcp_force=_v6(self.tcp_force[i]),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class SyncBatch:
    """Consecutive `/sync/sample`s as columns (what a tick resolving many frames emits)."""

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

    def result(self, i: int) -> SyncResult:
        """Row `i` as a `SyncResult`."""
        return SyncResult(
            seq=int(self.seq[i]),
            takktile_seq=int(self.takktile_seq[i]),
            stamp_ns=int(self.stamp_ns[i]),
            mode=self.mode,
            robot=self.robot.at(i),
            pressure_kpa=tuple(self.pressure_kpa[i].tolist()),
            pressure_zeroed_kpa=tuple(self.pressure_zeroed_kpa[i].tolist()),
            pressure_zeroed_counts=tuple(self.pressure_zeroed_counts[i].tolist()),
            temperature_c=tuple(self.temperature_c[i].tolist()),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class DiagnosticEntry:
    """One diagnostic_msgs/DiagnosticStatus, as plain data."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...] = ()


class SyncSink(Protocol):
    """Where the loop's output goes (the session writes it to the trial file)."""

    def on_robot(self, sample: Stamped[RobotSample]) -> None: ...

    def on_frame(self, frame: Stamped[FrameLike], compensated: Compensated) -> None: ...

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None: ...

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None: ...

    def on_sync(self, result: SyncResult) -> None: ...

    def on_sync_batch(self, batch: SyncBatch) -> None: ...

    def on_diagnostics(self, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None: ...


class RobotHistory:
    """Recent robot samples ordered by sample time; answers "the robot state at time t"."""

    def __init__(self, config: SyncConfig) -> None:
        self.config = config
        self._items: list[Stamped[RobotSample]] = []
        self._times: list[int] = []
        self.latest_receive_ns: int | None = None

    def __len__(self) -> int:
        return len(self._items)

    def add(self, item: Stamped[RobotSample]) -> None:
        t = item.value.sample_ns
        if not self._times or t >= self._times[-1]:
            self._items.append(item)
            self._times.append(t)
        else:  # the clock mapping lowered its offset: keep the order by sample time
            i = bisect.bisect_right(self._times, t)
            self._items.insert(i, item)
            self._times.insert(i, t)
        r = item.receive_ns
        self.latest_receive_ns = r if self.latest_receive_ns is None else max(self.latest_receive_ns, r)

    def trim(self, before_ns: int) -> None:
        """Forget samples taken before `before_ns`, keeping at least the newest two."""
        i = min(bisect.bisect_left(self._times, before_ns), max(0, len(self._times) - 2))
        if i > 0:
            del self._items[:i]
            del self._times[:i]

    def resolve(self, t_ns: int, mode: SyncMode, *, may_wait: bool) -> RobotAt | None:
        """The robot state at `t_ns`; None to wait for data still to come (only if `may_wait`)."""
        if mode == "last":
            return self._last_received(t_ns, may_wait=may_wait)
        return self._interpolated(t_ns, may_wait=may_wait)

    def resolve_rows(self, t_ns: I64, may_wait: Bools) -> RobotRows:
        """`resolve(t, "interpolate", may_wait=w)` of ascending frame times, up to the first wait.

        The rows cover the frames before the first one that must wait (all when none must).
        """
        n = int(t_ns.size)
        lo = max(0, bisect.bisect_right(self._times, int(t_ns[0])) - 1) if n else 0
        hi = min(len(self._items), bisect.bisect_right(self._times, int(t_ns[-1])) + 1) if n else 0
        items = self._items[lo:hi]
        m = len(items)
        times = np.asarray(self._times[lo:hi], dtype=np.int64)
        i = np.searchsorted(times, t_ns, side="right")
        has_a, has_b = i > 0, i < m
        ia, ib = np.maximum(i - 1, 0), np.minimum(i, max(m - 1, 0))
        if m == 0:
            times = np.zeros(1, dtype=np.int64)
        ta, tb = times[ia], times[ib]
        exact = has_a & (ta == t_ns)
        between = exact | (has_a & has_b & (tb - ta <= self.config.max_bracket_ns))
        wait = ~between & ~has_b & may_wait
        k = int(np.argmax(wait)) if wait.any() else n
        ia, ib, ta, tb, t = ia[:k], ib[:k], ta[:k], tb[:k], t_ns[:k]
        has_a, exact, between = has_a[:k], exact[:k], between[:k]
        nan = np.full((k, 6), math.nan)
        if m:
            state = np.array(
                [(*it.value.tcp_pose, *it.value.tcp_speed, *it.value.tcp_force) for it in items],
                dtype=np.float64,
            ).reshape(m, 18)
            pose, speed, force = state[:, :6], state[:, 6:12], state[:, 12:]
            seqs = np.fromiter((it.seq for it in items), dtype=np.int64, count=m)
            span = (tb - ta).astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.where(span > 0, np.clip((t - ta) / span, 0.0, 1.0), 0.0)
            a_only = (exact | ~between)[:, None]  # on its own sample, or held
            values = [
                np.where(a_only, rows[ia], mix(rows[ia], rows[ib], u))
                for rows, mix in ((pose, interpolate_poses), (speed, lerp_rows), (force, lerp_rows))
            ]
            pose_at, speed_at, force_at = (np.where(has_a[:, None], v, nan) for v in values)
            seq = np.where(has_a, seqs[ia], 0)
        else:
            pose_at = speed_at = force_at = nan
            seq = np.zeros(k, dtype=np.int64)
        age = np.where(has_a, t - ta, 0)
        return RobotRows(
            valid=between | (has_a & (age <= self.config.max_robot_age_ns)),
            seq=seq,
            age_ns=age,
            skew_ns=np.where(between, 0, age),
            bracketed=between,
            tcp_pose=pose_at,
            tcp_speed=speed_at,
            tcp_force=force_at,
        )

    def _interpolated(self, t_ns: int, *, may_wait: bool) -> RobotAt | None:
        i = bisect.bisect_right(self._times, t_ns)
        a = self._items[i - 1] if i > 0 else None
        b = self._items[i] if i < len(self._items) else None
        if a is not None and (a.value.sample_ns == t_ns or (b is not None and self._bracket(a, b))):
            return self._between(a, b, t_ns)
        if b is None and may_wait:
            return None
        return self._held(a, t_ns)

    def _bracket(self, a: Stamped[RobotSample], b: Stamped[RobotSample]) -> bool:
        return b.value.sample_ns - a.value.sample_ns <= self.config.max_bracket_ns

    def _between(self, a: Stamped[RobotSample], b: Stamped[RobotSample] | None, t_ns: int) -> RobotAt:
        va = a.value
        age = t_ns - va.sample_ns
        if b is None or age == 0:
            pose, speed, force = va.tcp_pose, va.tcp_speed, va.tcp_force
        else:
            vb = b.value
            u = fraction(va.sample_ns, vb.sample_ns, t_ns)
            pose = interpolate_pose(va.tcp_pose, vb.tcp_pose, u)
            speed = lerp6(va.tcp_speed, vb.tcp_speed, u)
            force = lerp6(va.tcp_force, vb.tcp_force, u)
        return RobotAt(
            valid=True,
            seq=a.seq,
            age_ns=age,
            skew_ns=0,
            bracketed=True,
            tcp_pose=pose,
            tcp_speed=speed,
            tcp_force=force,
        )

    def _held(self, a: Stamped[RobotSample] | None, t_ns: int) -> RobotAt:
        if a is None:
            return NO_ROBOT
        v = a.value
        age = t_ns - v.sample_ns
        return RobotAt(
            valid=age <= self.config.max_robot_age_ns,
            seq=a.seq,
            age_ns=age,
            skew_ns=age,
            bracketed=False,
            tcp_pose=v.tcp_pose,
            tcp_speed=v.tcp_speed,
            tcp_force=v.tcp_force,
        )

    def _last_received(self, t_ns: int, *, may_wait: bool) -> RobotAt | None:
        # A sample received after t proves every sample received before t is already here.
        if may_wait and (self.latest_receive_ns is None or self.latest_receive_ns <= t_ns):
            return None
        j = bisect.bisect_right(self._times, t_ns) - 1
        while j >= 0 and self._items[j].receive_ns > t_ns:
            j -= 1
        return self._held(self._items[j] if j >= 0 else None, t_ns)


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
    """Drains the handlers on an absolute schedule and emits one sync sample per frame."""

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
    ) -> None:
        if len(channels) != 6:
            raise ValueError(f"a unit has 6 channels, got {len(channels)}")
        self.config = config or SyncConfig()
        self.takktile = takktile
        self.robot = robot
        self._compensate = compensate
        self._channels = list(channels)
        self.sink = sink
        self.clock = clock
        self._force = force or TcpForceSource()
        self._replace_force = not isinstance(self._force, TcpForceSource)
        self.period_ns = self.config.period_ns
        self.history = RobotHistory(self.config)
        self.timing = TimingCollector(self.period_ns)
        self.counters = LoopCounters()
        self._pending: deque[tuple[Stamped[FrameLike], Compensated]] = deque()
        self._seq = 0
        self._t0_ns: int | None = None
        self._k = 0
        self._last_summary_ns: int | None = None
        self._last_sync_time_ns = 0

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

    def run(self, should_stop: Callable[[], bool], *, stride: int = 1) -> None:
        """Tick on the schedule until `should_stop()` (checked before each tick); resumable.

        `stride` > 1 ticks on every stride-th deadline only (a replay on a virtual clock).
        """
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        if self._t0_ns is None:
            self.start()
        while not should_stop():
            self.step(stride)

    def step(self, stride: int = 1) -> None:
        """Sleep to the next deadline and run one tick (the next deadline is `stride` later)."""
        deadline = self.deadline_ns(self._k)
        self.clock.sleep_until(deadline)
        wake = self.clock.now_ns()
        self.tick(deadline_ns=deadline, wake_ns=wake)
        end = self.clock.now_ns()
        self._k += stride
        if end > self.deadline_ns(self._k):  # overran: skip the deadlines already passed
            assert self._t0_ns is not None
            k_next = (end - self._t0_ns) // self.period_ns + 1
            skipped = k_next - self._k
            self._k = k_next
            self.counters.skipped_deadlines += skipped
            self.timing.skipped(skipped)

    def tick(self, *, deadline_ns: int, wake_ns: int, final: bool = False) -> None:
        """One tick's work (public for tests): drain, write raw streams, sync, diagnostics."""
        clock = self.clock
        self._drain_robot()
        t1 = clock.now_ns()
        self._drain_frames()
        t2 = clock.now_ns()
        self._resolve(t2, final=final)
        t3 = clock.now_ns()
        late = wake_ns - deadline_ns > self.config.late_tick_ns
        self.counters.ticks += 1
        if late:
            self.counters.late_ticks += 1
        self._diagnostics(t3)
        end = clock.now_ns()
        stages = {
            "robot": t1 - wake_ns,
            "frames": t2 - t1,
            "sync": t3 - t2,
            "diagnostics": end - t3,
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
    def _drain_robot(self) -> None:
        drained = self.robot.drain()
        if self._replace_force:
            drained = [
                Stamped(
                    it.seq,
                    it.receive_ns,
                    dataclasses.replace(it.value, tcp_force=self._force.wrench(it.value)),
                )
                for it in drained
            ]
        for item in drained:
            self.history.add(item)
        if len(drained) >= BATCH_MIN_FRAMES:
            self.sink.on_robots(drained)
        else:
            for item in drained:
                self.sink.on_robot(item)
        self.counters.robot_samples += len(drained)

    def _drain_frames(self) -> None:
        drained = self.takktile.drain()
        compensated = [self._compensate(item.value) for item in drained]
        if len(drained) >= BATCH_MIN_FRAMES:
            self.sink.on_frames(drained, compensated)
        else:
            for item, c in zip(drained, compensated, strict=True):
                self.sink.on_frame(item, c)
        self._pending.extend(zip(drained, compensated, strict=True))
        self.counters.frames += len(drained)

    def _resolve(self, now_ns: int, *, final: bool) -> None:
        robot_up = self.robot.connected
        mode = self.config.mode
        if mode == "interpolate" and len(self._pending) >= BATCH_MIN_FRAMES:
            self._resolve_rows(now_ns, final=final or not robot_up)
            return
        while self._pending:
            item, compensated = self._pending[0]
            t = item.receive_ns
            may_wait = not final and robot_up and now_ns - t < self.config.max_wait_ns
            at = self.history.resolve(t, mode, may_wait=may_wait)
            if at is None:
                break
            self._pending.popleft()
            self._emit(item, compensated, at)

    def _emit(self, item: Stamped[FrameLike], c: Compensated, at: RobotAt) -> None:
        ch = self._channels
        result = SyncResult(
            seq=self._seq,
            takktile_seq=item.seq,
            stamp_ns=item.receive_ns,
            mode=self.config.mode,
            robot=at,
            pressure_kpa=_pick(c.pressure_kpa, ch),
            pressure_zeroed_kpa=_pick(c.pressure_zeroed_kpa, ch),
            pressure_zeroed_counts=_pick(c.pressure_zeroed_counts, ch),
            temperature_c=_pick(c.temperature_c, ch),
        )
        self._seq += 1
        self.counters.synced += 1
        if not at.bracketed:
            self.counters.held += 1
        if not at.valid:
            self.counters.invalid += 1
        self.timing.sample(item.receive_ns, at.skew_ns)
        self.sink.on_sync(result)

    def _resolve_rows(self, now_ns: int, *, final: bool) -> None:
        """`_resolve` of many pending frames at once (interpolate mode); the same results."""
        pending = self._pending
        n = len(pending)
        t = np.fromiter((item.receive_ns for item, _ in pending), dtype=np.int64, count=n)
        may_wait = np.zeros(n, dtype=np.bool_) if final else (now_ns - t < self.config.max_wait_ns)
        robot = self.history.resolve_rows(t, may_wait)
        k = int(robot.seq.size)
        if k == 0:
            return
        done = [pending.popleft() for _ in range(k)]
        comps = [c for _, c in done]
        ch = self._channels
        batch = SyncBatch(
            seq=np.arange(self._seq, self._seq + k, dtype=np.int64),
            takktile_seq=np.fromiter((item.seq for item, _ in done), dtype=np.int64, count=k),
            stamp_ns=t[:k],
            mode=self.config.mode,
            robot=robot,
            pressure_kpa=_pick_rows([c.pressure_kpa for c in comps], ch),
            pressure_zeroed_kpa=_pick_rows([c.pressure_zeroed_kpa for c in comps], ch),
            pressure_zeroed_counts=_pick_rows([c.pressure_zeroed_counts for c in comps], ch),
            temperature_c=_pick_rows([c.temperature_c for c in comps], ch),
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
        entries = [_stream_entry(self.takktile.stats()), _stream_entry(self.robot.stats())]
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


def _pick(values: FloatArray | Sequence[float], channels: Sequence[int | None]) -> tuple[float, ...]:
    return tuple(math.nan if i is None else float(values[i]) for i in channels)


def _pick_rows(values: Sequence[FloatArray], channels: Sequence[int | None]) -> FloatRows:
    rows = np.asarray(values, dtype=np.float64)
    out = np.full((len(values), len(channels)), math.nan)
    for j, i in enumerate(channels):
        if i is not None:
            out[:, j] = rows[:, i]
    return out


def _v6(row: npt.NDArray[np.float64]) -> Vector6:
    a, b, c, d, e, f = row.tolist()
    return (a, b, c, d, e, f)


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
