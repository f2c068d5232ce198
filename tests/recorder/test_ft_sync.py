"""The wrist sensor in the sync loop (virtual clock): /ft/wrench raw, /robot/state untouched,
/sync/sample's wrench the sensor's, interpolated at each frame's time and mapped to the fingertip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from recorder.ft_mount import FtMount
from recorder.ft_stream import FtForceSource, FtStream
from recorder.handlers import StreamHandler
from recorder.sources import ListReplaySource, RobotSample
from recorder.sync import SyncConfig, SyncLoop
from recorder.wrench import WrenchSample
from tests.recorder.fakes import ListSink, compensate
from tests.recorder.test_sync import MS, RecordingClock, frames_at, robot_line

DOWN = (0.0, 0.0, 0.1, math.pi, 0.0, 0.0)  # fingertip pointing down: sensor z = base -z
RAMP_N_PER_S = 20.0  # the contact force grows linearly: interpolation must be exact


def ft_reading(t_ns: int, seq: int, latency_ns: int) -> WrenchSample:
    """The sensor pressed with F(t) = ramp·t upward (base): it reads -F along its own z."""
    return WrenchSample(receive_ns=t_ns + latency_ns, seq=seq, fx=0.0, fy=0.0,
                        fz=-RAMP_N_PER_S * t_ns / 1e9, mx=0.0, my=0.0, mz=0.0)  # fmt: skip


def build(ft: list[WrenchSample], robots: list[RobotSample]) -> tuple[SyncLoop, ListSink]:
    clock = RecordingClock(0)
    sink = ListSink()
    takktile: StreamHandler[object] = StreamHandler(
        ListReplaySource("takktile", frames_at([3 * MS + k * 10 * MS for k in range(60)])), clock=clock
    )
    robot: StreamHandler[RobotSample] = StreamHandler(ListReplaySource("robot", robots), clock=clock)
    stream = FtStream(ListReplaySource("ft300", ft), FtMount(), clock=clock)
    for h in (takktile, robot, stream.handler):
        clock.add_listener(h.pump)
    loop = SyncLoop(
        takktile=takktile,  # type: ignore[arg-type]
        robot=robot,
        compensate=compensate,
        channels=list(range(6)),
        sink=sink,
        clock=clock,
        config=SyncConfig(),
        force=FtForceSource(stream),
        other_streams=(stream.handler,),
    )
    return loop, sink


def pointing_down(robots: list[RobotSample]) -> list[RobotSample]:
    import dataclasses

    return [dataclasses.replace(r, tcp_pose=(r.tcp_pose[0], *DOWN[1:])) for r in robots]


def test_sync_wrench_is_the_sensors_interpolated_at_the_frame_time() -> None:
    robots = pointing_down(robot_line(0, 700 * MS, 8 * MS, latency_ns=1 * MS))
    ft = [ft_reading(t, i, latency_ns=0) for i, t in enumerate(range(0, 700 * MS, 10 * MS))]
    loop, sink = build(ft, robots)
    loop.start(0)
    for _ in range(65):
        loop.step()
    loop.finish()
    out = sink.sync
    assert len(out) == 60
    for s in out:
        expected = RAMP_N_PER_S * s.stamp_ns / 1e9  # the environment pushes up: +Fz in the base frame
        assert s.robot.tcp_force[2] == pytest.approx(expected, abs=1e-9)
        assert np.allclose(s.robot.tcp_force[:2], 0.0, atol=1e-12)
    assert [r.value.tcp_force for r in sink.robot] == [r.tcp_force for r in robots[: len(sink.robot)]]
    assert [w.value.seq for w in sink.wrenches] == list(range(len(sink.wrenches)))
    assert len(sink.wrenches) >= 60
    ft_entries = [e for _, entries in sink.diagnostics for e in entries if "ft300" in str(e)]
    assert ft_entries, "the sensor's stream is in /diagnostics"


def test_a_silent_sensor_gives_nan_not_a_stalled_recording() -> None:
    robots = pointing_down(robot_line(0, 700 * MS, 8 * MS, latency_ns=1 * MS))
    ft = [ft_reading(t, i, latency_ns=0) for i, t in enumerate(range(0, 300 * MS, 10 * MS))]
    loop, sink = build(ft, robots)
    loop.start(0)
    for _ in range(65):
        loop.step()
    loop.finish()
    out = sink.sync
    assert len(out) == 60  # every frame synced although the sensor went quiet at 0.3 s
    late = [s for s in out if s.stamp_ns > 400 * MS]
    early = [s for s in out if s.stamp_ns < 280 * MS]
    assert late and all(math.isnan(s.robot.tcp_force[2]) for s in late)
    assert early and all(math.isfinite(s.robot.tcp_force[2]) for s in early)
