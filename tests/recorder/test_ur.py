"""RobotReceiver over the real ur-rtde client against the emulated controller; clock mapping, gaps."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import pytest

from recorder.errors import DeviceLostError, DeviceNotFoundError, RecorderConfigError
from recorder.sources import RobotSample
from recorder.ur import ClockMapper, RobotConfig, RobotGapDetector, RobotReceiver, snap_rate_hz
from sim.launcher import SimRig

MS = 1_000_000


def sample(t_s: float) -> RobotSample:
    zero = (0.0,) * 6
    return RobotSample(
        controller_time_s=t_s, receive_ns=0, sample_ns=0, tcp_pose=zero, tcp_speed=zero, tcp_force=zero
    )


def read_n(receiver: RobotReceiver, n: int, timeout_s: float = 5.0) -> list[RobotSample]:
    out: list[RobotSample] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        s = receiver.read(100)
        if s is not None:
            out.append(s)
    return out


# -- pure parts -----------------------------------------------------------------------------
def test_clock_mapper_takes_the_smallest_delay() -> None:
    mapper = ClockMapper(max_drift_ppm=0)
    # controller time 1.000 s, 1.008 s, 1.016 s received with delays 3, 1, 2 ms; host = ctrl + 5 s
    host = 5_000 * MS
    assert mapper.map(1.000, host + 1_000 * MS + 3 * MS) == host + 1_000 * MS + 3 * MS
    assert mapper.map(1.008, host + 1_008 * MS + 1 * MS) == host + 1_008 * MS + 1 * MS
    assert mapper.map(1.016, host + 1_016 * MS + 2 * MS) == host + 1_016 * MS + 1 * MS  # min kept
    assert mapper.offset_ns == host + 1 * MS


def test_clock_mapper_follows_a_slow_controller_clock_within_the_drift_allowance() -> None:
    mapper = ClockMapper(max_drift_ppm=100)
    mapper.map(0.0, 0)
    # The controller clock runs 50 ppm slow: host time advances 1.00005 s per controller second.
    for k in range(1, 101):
        mapped = mapper.map(float(k), round(k * 1.00005e9))
    assert abs(mapped - round(100 * 1.00005e9)) < 1_000  # tracks it (a plain minimum lags 5 ms)


def test_clock_mapper_restarts_when_controller_time_goes_back() -> None:
    mapper = ClockMapper()
    mapper.map(100.0, 200 * 10**9)
    assert mapper.map(1.0, 300 * 10**9) == 300 * 10**9


def test_gap_detector_counts_missing_packages() -> None:
    detector = RobotGapDetector(125.0)
    assert detector(sample(1.000), sample(1.008)) == 0
    assert detector(sample(1.008), sample(1.032)) == 2
    assert detector(sample(1.032), sample(1.032)) == 0  # same package
    assert detector(sample(1.032), sample(0.5)) == 0  # controller restarted
    assert detector(sample(float("nan")), sample(1.0)) == 0  # replayed, no controller time
    learning = RobotGapDetector()
    assert learning(sample(0.0), sample(0.016)) == 0  # no period known yet
    assert learning(sample(0.016), sample(0.024)) == 0  # learns 8 ms
    assert learning(sample(0.024), sample(0.048)) == 2


def test_snap_rate() -> None:
    assert snap_rate_hz(0.008) == 125.0
    assert snap_rate_hz(0.0021) == 500.0


def test_config_validation() -> None:
    with pytest.raises(RecorderConfigError, match="host"):
        RobotConfig(host="")
    with pytest.raises(RecorderConfigError, match="frequency"):
        RobotConfig(host="h", frequency_hz=900)


# -- against the emulated controller --------------------------------------------------------
def test_unreachable_controller_gives_an_actionable_error() -> None:
    receiver = RobotReceiver(RobotConfig(host="127.0.0.254", connect_timeout_s=0.5))
    with pytest.raises(DeviceNotFoundError, match=r"cannot connect to the UR controller at 127\.0\.0\.254"):
        receiver.connect()


@pytest.mark.parametrize(("fixture", "rate_hz"), [("sim_rig", 125.0), ("sim_rig_eseries", 500.0)])
def test_streams_every_package_at_the_controller_rate(
    fixture: str, rate_hz: float, request: pytest.FixtureRequest
) -> None:
    rig: SimRig = request.getfixturevalue(fixture)
    with RobotReceiver(RobotConfig(host=rig.host)) as receiver:
        assert receiver.frequency_hz == rate_hz
        assert receiver.controller_version.startswith("URSoftware")
        samples = read_n(receiver, int(rate_hz // 2))
    times = [s.controller_time_s for s in samples]
    assert all(b > a for a, b in itertools.pairwise(times))
    exact = [(b - a) * rate_hz for a, b in itertools.pairwise(times)]
    steps = [round(x) for x in exact]
    # The controller's clock ticks in whole cycles of its rate, and most packages are consecutive.
    assert all(abs(x - k) < 0.01 for x, k in zip(exact, steps, strict=True))
    assert max(set(steps), key=steps.count) == 1
    # Python polling misses packages now and then (more on a loaded machine): they are counted,
    # never hidden. The gap detector counts every missed package from the controller clock alone.
    detector = RobotGapDetector(rate_hz)
    assert sum(detector(a, b) for a, b in itertools.pairwise(samples)) == sum(k - 1 for k in steps)
    for s in samples:
        assert s.sample_ns <= s.receive_ns  # taken before it was received
        assert len(s.tcp_pose) == len(s.tcp_speed) == len(s.tcp_force) == 6


def test_drop_is_detected_and_reconnect_resumes(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig(controller="cb3")
    with RobotReceiver(RobotConfig(host=rig.host)) as receiver:
        before = read_n(receiver, 10)
        rig.faults.drop_rtde()
        with pytest.raises(DeviceLostError, match="RTDE"):
            read_n(receiver, 1000, timeout_s=5.0)
        receiver.reconnect()
        after = read_n(receiver, 10)
    assert len(before) == len(after) == 10
    assert after[0].controller_time_s > before[-1].controller_time_s


class StalledInterface:
    """An `RtdeReceive` whose stream has stopped while ur-rtde still calls it connected."""

    def __init__(self) -> None:
        self.connected = True
        self.timestamp = 1.0
        self.calls: list[str] = []

    def isConnected(self) -> bool:  # noqa: N802
        return self.connected

    def reconnect(self) -> bool:
        self.calls.append("reconnect")
        self.connected = True
        return True

    def disconnect(self) -> None:
        self.calls.append("disconnect")

    def getTimestamp(self) -> float:  # noqa: N802
        return self.timestamp

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        return [0.0] * 6

    getActualTCPSpeed = getActualTCPForce = getActualTCPPose  # noqa: N815


def test_a_stalled_link_is_never_reconnected_under_its_live_receive_thread() -> None:
    """reconnect() or disconnect() on a connected ur-rtde interface closes the socket under its
    receive thread (SIGSEGV on a 0.6 s stall): wait for the stream, or for ur-rtde to give up."""
    iface = StalledInterface()
    receiver = RobotReceiver(RobotConfig(host="h", stale_timeout_s=0.02), factory=lambda *_: iface)
    receiver._iface = iface  # connected earlier; connect() would probe a real port
    receiver._last_timestamp = 1.0
    with pytest.raises(DeviceLostError, match="still stalled"):
        receiver.reconnect()
    assert iface.calls == []
    iface.timestamp = 1.008  # the stream resumed: nothing to redo
    receiver.reconnect()
    assert iface.calls == []
    iface.connected = False  # ur-rtde gave up (2.5 s without data): its thread is gone
    receiver.reconnect()
    assert iface.calls == ["reconnect"]
