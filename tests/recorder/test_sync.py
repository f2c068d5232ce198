"""SyncLoop on a virtual clock: exact schedule, one sync sample per frame, interpolation, waiting."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from functools import partial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recorder.clock import VirtualClock
from recorder.handlers import HandlerConfig, StreamHandler
from recorder.replaygrid import ReplayLoop
from recorder.sources import ListReplaySource, RobotSample
from recorder.sync import RobotHistory, SyncConfig, SyncLoop, SyncMode
from tests.recorder.fakes import Frame, ListSink, QueueSource, SyncRow, compensate, robot_sample

MS = 1_000_000
SPEED_MPS = 0.05


class RecordingClock(VirtualClock):
    """A virtual clock that remembers every deadline it was asked to sleep until."""

    def __init__(self, start_ns: int = 0) -> None:
        super().__init__(start_ns)
        self.deadlines: list[int] = []

    def sleep_until(self, deadline_ns: int) -> None:
        self.deadlines.append(deadline_ns)
        super().sleep_until(deadline_ns)


def frames_at(stamps_ns: Sequence[int]) -> list[Frame]:
    return [Frame(t, pressure_adc=np.arange(6, dtype=np.uint16) + i) for i, t in enumerate(stamps_ns)]


def robot_line(start_ns: int, stop_ns: int, period_ns: int, latency_ns: int) -> list[RobotSample]:
    """Constant-velocity motion in x, sampled every `period_ns`, each received `latency_ns` late."""
    return [
        robot_sample(t, x=SPEED_MPS * t / 1e9, vx=SPEED_MPS, latency_ns=latency_ns)
        for t in range(start_ns, stop_ns, period_ns)
    ]


def build(
    frames: list[Frame],
    robots: list[RobotSample],
    *,
    mode: SyncMode = "interpolate",
    sink: ListSink | None = None,
    clock: RecordingClock | None = None,
    channels: Sequence[int | None] = range(6),
    stride: int | None = None,
    **config: int,
) -> tuple[SyncLoop, ListSink, RecordingClock]:
    """A loop over replayed devices (`stride`: a `ReplayLoop` ticking on every stride-th deadline)."""
    clock = clock or RecordingClock(0)
    sink = sink or ListSink()
    takktile: StreamHandler[Frame] = StreamHandler(ListReplaySource("takktile", frames), clock=clock)
    robot: StreamHandler[RobotSample] = StreamHandler(ListReplaySource("robot", robots), clock=clock)
    clock.add_listener(takktile.pump)
    clock.add_listener(robot.pump)
    loop = (SyncLoop if stride is None else partial(ReplayLoop, stride=stride))(
        takktile=takktile,  # type: ignore[arg-type]
        robot=robot,
        compensate=compensate,
        channels=list(channels),
        sink=sink,
        clock=clock,
        config=SyncConfig(mode=mode, **config),  # type: ignore[arg-type,unused-ignore]
    )
    return loop, sink, clock


def run_ticks(loop: SyncLoop, n: int, t0_ns: int = 0) -> None:
    loop.start(t0_ns)
    for _ in range(n):
        loop.step()


def synced(sink: ListSink) -> list[SyncRow]:
    return sink.sync


def test_schedule_is_absolute_deadlines() -> None:
    loop, _, clock = build([], [])
    run_ticks(loop, 5, t0_ns=1_000)
    assert clock.deadlines == [1_000 + k * 10 * MS for k in range(5)]
    assert loop.timing.ticks == 5 and loop.timing.overruns == 0


def test_overrun_skips_passed_deadlines_instead_of_bunching() -> None:
    clock = RecordingClock(0)

    class SlowSink(ListSink):
        def on_frames(self, frames: Sequence[object], compensated: Sequence[object]) -> None:
            super().on_frames(frames, compensated)  # type: ignore[arg-type]
            clock.advance_to(clock.now_ns() + 25 * MS)  # this tick's work takes 25 ms

    loop, _, _ = build(frames_at([15 * MS]), [], sink=SlowSink(), clock=clock)
    run_ticks(loop, 5)
    # ticks at 0, 10, 20 (drains the frame, ends at 45), then 50, 60: 30 and 40 skipped
    assert clock.deadlines == [0, 10 * MS, 20 * MS, 50 * MS, 60 * MS]
    assert loop.counters.skipped_deadlines == 2
    assert loop.timing.overruns == 3  # the overrunning tick and two skipped deadlines


def test_every_frame_exactly_once_with_interpolated_state() -> None:
    frame_times = [3 * MS + k * 10 * MS for k in range(100)]  # 100 Hz
    robots = robot_line(0, 1_100 * MS, 8 * MS, latency_ns=1 * MS)  # 125 Hz, 1 ms late
    loop, sink, _ = build(frames_at(frame_times), robots)
    run_ticks(loop, 105)
    loop.finish()
    out = synced(sink)
    assert [s.takktile_seq for s in out] == list(range(100))
    assert [s.seq for s in out] == list(range(100))
    assert [s.stamp_ns for s in out] == frame_times
    assert len(sink.frames) == 100
    assert [r.seq for r in sink.robot] == list(range(sum(r.receive_ns <= 1_040 * MS for r in robots)))
    for s in out:
        assert s.robot.valid and s.robot.bracketed and s.robot.skew_ns == 0
        assert math.isclose(s.robot.tcp_pose[0], SPEED_MPS * s.stamp_ns / 1e9, abs_tol=1e-12)
        assert 0 <= s.robot.age_ns < 8 * MS
        assert s.robot.tcp_speed[0] == pytest.approx(SPEED_MPS)
    assert loop.counters.held == 0
    assert loop.timing.report([]).skew_p99_ns == 0


def test_robot_seq_is_the_sample_at_or_before_the_frame() -> None:
    robots = robot_line(0, 100 * MS, 8 * MS, latency_ns=0)
    loop, sink, _ = build(frames_at([20 * MS]), robots)
    run_ticks(loop, 5)
    (s,) = synced(sink)
    assert s.robot.seq == 2  # sample at 16 ms; next at 24 ms
    assert s.robot.age_ns == 4 * MS
    assert s.pressure_kpa == (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    assert s.pressure_zeroed_counts == (-2.0, -1.0, 0.0, 1.0, 2.0, 3.0)


def test_frame_waits_for_its_later_bracket() -> None:
    # The sample taken at 16 ms arrives only at 25 ms: the frame received at 12 ms must wait.
    robots = [robot_sample(8 * MS, x=1.0), robot_sample(16 * MS, x=2.0, latency_ns=9 * MS)]
    loop, sink, _ = build(frames_at([12 * MS]), robots)
    run_ticks(loop, 3)  # ticks at 0, 10, 20
    assert synced(sink) == [] and loop.pending == 1
    loop.step()  # tick at 30 ms: the bracket is in
    (s,) = synced(sink)
    assert s.robot.bracketed and s.robot.tcp_pose[0] == pytest.approx(1.5)


def test_wait_is_bounded_then_holds_the_last_sample() -> None:
    robots = robot_line(0, 101 * MS, 8 * MS, latency_ns=0)  # stops after 96 ms
    loop, sink, _ = build(frames_at([105 * MS, 115 * MS]), robots, max_wait_ns=40 * MS)
    run_ticks(loop, 15)  # to 140 ms: neither frame has waited 40 ms yet
    assert synced(sink) == []
    loop.step()  # 150 ms: 45 ms after the first frame
    first = synced(sink)
    assert [s.stamp_ns for s in first] == [105 * MS]
    s = first[0]
    assert not s.robot.bracketed and s.robot.valid
    assert s.robot.skew_ns == s.robot.age_ns == 9 * MS  # held from the sample at 96 ms
    loop.finish()  # the rest go out without waiting
    assert [s.stamp_ns for s in synced(sink)] == [105 * MS, 115 * MS]
    assert loop.counters.held == 2


def test_stale_robot_data_is_flagged_invalid() -> None:
    robots = [robot_sample(0)]
    loop, sink, _ = build(frames_at([500 * MS]), robots, max_robot_age_ns=100 * MS)
    run_ticks(loop, 51)
    loop.finish()
    (s,) = synced(sink)
    assert not s.robot.valid and s.robot.age_ns == 500 * MS


def test_no_robot_data_at_all() -> None:
    loop, sink, _ = build(frames_at([5 * MS]), [])
    run_ticks(loop, 2)
    loop.finish()
    (s,) = synced(sink)
    assert not s.robot.valid and all(math.isnan(v) for v in s.robot.tcp_pose)


def test_no_waiting_while_the_robot_is_lost() -> None:
    clock = RecordingClock(0)
    takktile: StreamHandler[Frame] = StreamHandler(
        ListReplaySource("takktile", frames_at([5 * MS])), clock=clock
    )
    robot_source = QueueSource("robot")
    robot_source.put(robot_sample(1 * MS))
    robot: StreamHandler[RobotSample] = StreamHandler(
        robot_source,  # type: ignore[arg-type]
        clock=clock,
        config=HandlerConfig(read_timeout_ms=1, reconnect_initial_s=0.001),
    )
    robot.start()
    try:
        deadline = time.monotonic() + 5
        while robot.stats().received < 1 and time.monotonic() < deadline:
            time.sleep(0.001)
        robot_source.lose()
        while robot.connected and time.monotonic() < deadline:
            time.sleep(0.001)
        clock.add_listener(takktile.pump)
        sink = ListSink()
        loop = SyncLoop(
            takktile=takktile,  # type: ignore[arg-type]
            robot=robot,
            compensate=compensate,
            channels=list(range(6)),
            sink=sink,
            clock=clock,
        )
        run_ticks(loop, 2)  # tick at 10 ms: the frame goes out at once, held
    finally:
        robot.stop()
    (s,) = synced(sink)
    assert not s.robot.bracketed and s.robot.age_ns == 4 * MS
    messages = [e.message for _, entries in sink.diagnostics for e in entries]  # type: ignore[attr-defined]
    assert any("robot lost" in m for m in messages)


def test_last_mode_uses_the_newest_sample_received_before_the_frame() -> None:
    # Samples taken every 8 ms, each received 3 ms later.
    robots = robot_line(0, 200 * MS, 8 * MS, latency_ns=3 * MS)
    loop, sink, _ = build(frames_at([20 * MS, 26 * MS, 50 * MS]), robots, mode="last")
    run_ticks(loop, 10)
    loop.finish()
    out = synced(sink)
    # 20 ms: newest received is taken at 16 (rx 19); 26 ms: taken at 16 (the 24 ms one arrives at 27)
    # 50 ms: taken at 40 (rx 43; the 48 ms one arrives at 51)
    assert [s.robot.age_ns for s in out] == [4 * MS, 10 * MS, 10 * MS]
    assert [s.robot.skew_ns for s in out] == [4 * MS, 10 * MS, 10 * MS]
    assert [s.robot.seq for s in out] == [2, 2, 5]
    assert all(s.mode == "last" and not s.robot.bracketed for s in out)
    assert out[1].robot.tcp_pose[0] == pytest.approx(SPEED_MPS * 0.016)


def test_dead_channels_record_nan() -> None:
    loop, sink, _ = build(frames_at([5 * MS]), [], channels=[0, None, 1, 2, 3, 4])
    run_ticks(loop, 2)
    loop.finish()
    (s,) = synced(sink)
    assert s.pressure_kpa[0] == 0.0 and math.isnan(s.pressure_kpa[1]) and s.pressure_kpa[2] == 1.0


def test_diagnostics_summary_once_per_period() -> None:
    loop, sink, _ = build([], [], diagnostics_period_ns=1_000 * MS)
    run_ticks(loop, 250)  # 2.49 s
    stamps = [t for t, _ in sink.diagnostics]
    assert stamps == [0, 1_000 * MS, 2_000 * MS]
    names = {e.name for _, entries in sink.diagnostics for e in entries}  # type: ignore[attr-defined]
    assert names == {"slipkit/recorder/takktile", "slipkit/recorder/robot", "slipkit/recorder/sync"}


def test_history_keeps_sample_time_order() -> None:
    history = RobotHistory(SyncConfig())
    from recorder.handlers import Stamped

    for seq, t in enumerate([0, 8, 7, 16]):  # a lowered clock offset can reorder sample times
        history.add([Stamped(seq, t, robot_sample(t))])
    at = history.resolve(np.array([7]), "interpolate", np.zeros(1, dtype=np.bool_))
    assert at.seq.tolist() == [2] and at.age_ns.tolist() == [0]
    history.trim(100)
    assert len(history) == 2  # always keeps the newest two
    at_once = RobotHistory(SyncConfig())
    at_once.add([Stamped(seq, t, robot_sample(t)) for seq, t in enumerate([0, 8, 7, 16])])  # one tick's
    at = at_once.resolve(np.array([7, 8]), "interpolate", np.zeros(2, dtype=np.bool_))
    assert at.seq.tolist() == [2, 1] and at.age_ns.tolist() == [0, 0]


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="sync mode"):
        SyncConfig(mode="nearest")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rate_hz"):
        SyncConfig(rate_hz=0)
    assert SyncConfig(rate_hz=125).period_ns == 8 * MS


def test_a_replay_tick_of_many_frames_emits_one_batch_with_the_fine_ticks_results() -> None:
    def run(stride: int) -> ListSink:
        frames = frames_at([k * 10 * MS + 3 * MS for k in range(60)])
        loop, sink, _ = build(frames, robot_line(0, 700 * MS, 8 * MS, latency_ns=MS), stride=stride)
        loop.start(0)
        for _ in range(600 // (10 * stride) + 2):
            loop.step()
        loop.finish()
        return sink

    batched, single = run(50), run(1)
    assert [len(b) for b in batched.batches] == [50, 10]  # 50 frames at 500 ms, 10 at finish
    assert {len(b) for b in single.batches[:-1]} <= {1, 2}  # a live tick: one or two frames
    a, b = synced(batched), synced(single)
    assert len(a) == 60 and a == b
    assert all(r.robot.bracketed for r in a)


def _replay(frames: list[Frame], robots: list[RobotSample], stride: int) -> list[SyncRow]:
    loop, sink, _ = build(frames, robots, stride=stride)
    t0 = min([f.receive_ns for f in frames] + [r.receive_ns for r in robots])
    loop.start(t0)
    tk, rb = loop.takktile, loop.robot
    loop.run(lambda: tk.exhausted and rb.exhausted and loop.counters.ticks > 0)
    loop.finish()
    return synced(sink)


@settings(max_examples=200, deadline=None)
@given(
    robot_steps=st.lists(st.integers(1, 12), min_size=1, max_size=120),  # ms between robot samples
    latencies=st.lists(st.integers(0, 70), min_size=1, max_size=120),  # ms until each is received
    gaps=st.sets(st.integers(0, 119), max_size=3),  # robot outages after these samples
    frame_jitter=st.lists(st.integers(-3, 3), min_size=5, max_size=150),
    stride=st.sampled_from([3, 50, 100]),
)
def test_a_coarse_replay_tick_gives_the_sync_samples_of_one_tick_per_period(
    robot_steps: list[int], latencies: list[int], gaps: set[int], frame_jitter: list[int], stride: int
) -> None:
    """Waits, timeouts, held frames and late robot data come out exactly as with 10 ms ticks."""
    robots, t = [], 0
    for i, step in enumerate(robot_steps):
        t += (step + (250 if i in gaps else 0)) * MS
        latency = latencies[i % len(latencies)] * MS
        robots.append(robot_sample(t, x=0.001 * i, vx=0.01 * (i % 7), latency_ns=latency))
    frames = frames_at([5 * MS + k * 10 * MS + j * MS for k, j in enumerate(frame_jitter)])
    fine, coarse = _replay(frames, robots, 1), _replay(frames, robots, stride)
    assert len(coarse) == len(fine) == len(frames)
    for a, b in zip(coarse, fine, strict=True):
        assert (a.seq, a.takktile_seq, a.stamp_ns) == (b.seq, b.takktile_seq, b.stamp_ns)
        ra, rb = a.robot, b.robot
        assert (ra.valid, ra.seq, ra.age_ns, ra.skew_ns, ra.bracketed) == (
            rb.valid, rb.seq, rb.age_ns, rb.skew_ns, rb.bracketed
        ), (a, b)  # fmt: skip
        np.testing.assert_allclose(ra.tcp_pose, rb.tcp_pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ra.tcp_speed, rb.tcp_speed, rtol=0, atol=1e-12)
