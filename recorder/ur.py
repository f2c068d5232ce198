"""RobotReceiver: the UR arm's TCP state over RTDE (ur-rtde's receive interface), as a `Source`.

ur-rtde's `RTDEReceiveInterface` receives on its own thread and keeps only the newest package;
its getters read that cache. So the receiver polls `getTimestamp()` and takes a sample whenever
the controller time advances, re-reading the timestamp after the vectors to be sure all four
fields came from one package. Known pitfalls it handles (see the ur-rtde reference, §3 and §6):

* after a drop, `isConnected()` turns False while the getters keep returning the last values:
  a False `isConnected()`, or a timestamp that stops advancing for `stale_timeout_s`, raises
  `DeviceLostError`, and the handler then calls `reconnect()` (which redoes the handshake, or
  rebuilds the interface if that fails);
* Python polling can miss packages: gaps are detected from the controller timestamp
  (`RobotGapDetector`), never hidden;
* the controller clock is mapped onto the host clock with a running minimum of
  host-receive − controller time (`ClockMapper`), so a sample is placed at when it was taken,
  not when it arrived.
"""

from __future__ import annotations

import itertools
import logging
import math
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from recorder.errors import DeviceLostError, DeviceNotFoundError, RecorderConfigError
from recorder.interp import Vector6
from recorder.sources import RobotSample
from schemas.closing import ConnectsOnEnter

log = logging.getLogger(__name__)
RATE_STEPS = 5  # package steps looked at to find the controller's rate

#: The custom output recipe: exactly what a RobotSample holds.
RECIPE: tuple[str, ...] = ("timestamp", "actual_TCP_pose", "actual_TCP_speed", "actual_TCP_force")
RTDE_PORT = 30004
DASHBOARD_PORT = 29999
#: RTDE output rates a controller can use; a measured step is snapped to the nearest (Hz).
KNOWN_RATES_HZ = (500.0, 250.0, 125.0, 100.0, 62.5, 50.0, 25.0, 10.0)


class RtdeReceive(Protocol):
    """The part of ur-rtde's `RTDEReceiveInterface` the receiver uses (names are ur-rtde's)."""

    def isConnected(self) -> bool: ...  # noqa: N802

    def reconnect(self) -> bool: ...

    def disconnect(self) -> None: ...

    def getTimestamp(self) -> float: ...  # noqa: N802

    def getActualTCPPose(self) -> Sequence[float]: ...  # noqa: N802

    def getActualTCPSpeed(self) -> Sequence[float]: ...  # noqa: N802

    def getActualTCPForce(self) -> Sequence[float]: ...  # noqa: N802


#: `factory(host, frequency_hz, variables)` → a connected receive interface.
RtdeFactory = Callable[[str, float, list[str]], RtdeReceive]


def rtde_receive_interface(host: str, frequency_hz: float, variables: list[str]) -> RtdeReceive:
    """ur-rtde's real `RTDEReceiveInterface` (connects in the constructor)."""
    import rtde_receive  # the compiled ur-rtde module; imported late so tests can run without it

    iface: RtdeReceive = rtde_receive.RTDEReceiveInterface(host, frequency_hz, variables)
    return iface


@dataclass(frozen=True, kw_only=True)
class RobotConfig:
    """How to talk to the controller."""

    host: str
    frequency_hz: float = -1.0  # -1: the controller's own rate (125 Hz CB3, 500 Hz e-Series)
    poll_interval_s: float = 0.0003  # polling near the expected arrival of the next package
    early_wake_s: float = 0.0005  # start polling this long before the next package is due
    stale_timeout_s: float = 0.25  # no new timestamp for this long while "connected" = lost
    first_sample_timeout_s: float = 2.0
    connect_timeout_s: float = 2.0
    max_drift_ppm: float = 100.0  # how fast the clock mapping may follow a drifting controller

    def __post_init__(self) -> None:
        if not self.host:
            raise RecorderConfigError("the robot host must not be empty (e.g. ur://192.168.1.10)")
        if self.frequency_hz != -1.0 and not 0 < self.frequency_hz <= 500:
            raise RecorderConfigError(
                f"RTDE frequency must be -1 (controller default) or 0..500 Hz, not {self.frequency_hz}"
            )
        if not 0 < self.poll_interval_s <= 0.01:
            raise RecorderConfigError(
                f"poll_interval_s must be within (0, 0.01] s, got {self.poll_interval_s}"
            )
        if self.early_wake_s < 0:
            raise RecorderConfigError(f"early_wake_s must be >= 0, got {self.early_wake_s}")
        if min(self.stale_timeout_s, self.first_sample_timeout_s, self.connect_timeout_s) <= 0:
            raise RecorderConfigError("RTDE timeouts must be > 0 s")
        if self.max_drift_ppm < 0:
            raise RecorderConfigError(f"max_drift_ppm must be >= 0, got {self.max_drift_ppm}")


class ClockMapper:
    """Maps controller time onto the host monotonic clock.

    Each sample gives an upper bound of the offset (host receive − controller time): the true
    offset plus a non-negative transport delay. The running minimum converges on the smallest
    delay seen. It may rise by `max_drift_ppm` of the elapsed controller time, so a controller
    clock that runs slow against the host is followed instead of lagging further and further;
    a controller time that goes backwards (controller restarted) starts afresh.
    """

    def __init__(self, max_drift_ppm: float = 100.0) -> None:
        self._drift = max_drift_ppm * 1e-6
        self._offset_ns: int | None = None
        self._last_controller_ns = 0

    @property
    def offset_ns(self) -> int | None:
        """The current estimate of host − controller time (None before the first sample)."""
        return self._offset_ns

    def reset(self) -> None:
        self._offset_ns = None

    def map(self, controller_time_s: float, receive_ns: int) -> int:
        """The host monotonic time (ns) at which the controller took the sample."""
        controller_ns = round(controller_time_s * 1e9)
        observed = receive_ns - controller_ns
        if self._offset_ns is None or controller_ns < self._last_controller_ns:
            self._offset_ns = observed
        else:
            allowed = self._offset_ns + int((controller_ns - self._last_controller_ns) * self._drift)
            self._offset_ns = min(allowed, observed)
        self._last_controller_ns = controller_ns
        return controller_ns + self._offset_ns


class RobotGapDetector:
    """Counts controller packages missing between two samples, from the controller timestamp.

    The period is the configured one, or the smallest positive step seen so far (a missed package
    only ever makes a step longer, and controller time is quantised to its cycle).
    """

    def __init__(self, frequency_hz: float | None = None) -> None:
        self._period_s = 1.0 / frequency_hz if frequency_hz and frequency_hz > 0 else math.inf

    @property
    def period_s(self) -> float:
        return self._period_s

    def __call__(self, previous: RobotSample, current: RobotSample) -> int:
        step = current.controller_time_s - previous.controller_time_s
        if not step > 0:  # same package, controller restarted, or no controller time (NaN)
            return 0
        if step < self._period_s * 0.75:
            self._period_s = step
            return 0
        if step < 1.5 * self._period_s:
            return 0
        return max(0, round(step / self._period_s) - 1)


def snap_rate_hz(step_s: float) -> float:
    """The known RTDE rate closest to a measured timestamp step."""
    return min(KNOWN_RATES_HZ, key=lambda hz: abs(1.0 / hz - step_s))


def _vector6(values: Sequence[float], what: str) -> Vector6:
    if len(values) != 6:
        raise DeviceLostError(f"the controller sent {len(values)} values for {what}, expected 6")
    return (
        float(values[0]),
        float(values[1]),
        float(values[2]),
        float(values[3]),
        float(values[4]),
        float(values[5]),
    )


class RobotReceiver(ConnectsOnEnter):
    """The robot stream: one `RobotSample` per controller package (a `recorder.sources.Source`)."""

    def __init__(
        self,
        config: RobotConfig,
        *,
        factory: RtdeFactory = rtde_receive_interface,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.config = config
        self._factory = factory
        self._now_ns = monotonic_ns
        self._iface: RtdeReceive | None = None
        self.clock = ClockMapper(config.max_drift_ppm)
        self._last_timestamp = -1.0
        self._last_new_ns = 0
        self._last_sample_ns: int | None = None
        self.frequency_hz = 0.0  # measured at connect
        self.controller_version = ""

    @property
    def name(self) -> str:
        return "robot"

    @property
    def url(self) -> str:
        return f"ur://{self.config.host}"

    def connect(self) -> None:
        """Open the RTDE connection with the custom recipe and wait for data to flow."""
        if self._iface is not None:
            return
        self._iface = self._build()
        self.frequency_hz = self._measure_rate()
        self.controller_version = query_controller_version(self.config.host)
        log.info(
            "RTDE connected to %s at %.1f Hz (%s)",
            self.config.host,
            self.frequency_hz,
            self.controller_version,
        )

    def _build(self) -> RtdeReceive:
        host = self.config.host
        # A plain TCP probe first: fails fast with our own message on an unreachable host (and
        # spares the terminal ur-rtde's stderr chatter while a lost controller is retried).
        try:
            socket.create_connection((host, RTDE_PORT), timeout=self.config.connect_timeout_s).close()
        except OSError as exc:
            raise DeviceNotFoundError(
                f"cannot connect to the UR controller at {host} (RTDE, port {RTDE_PORT}): "
                f"{exc.strerror or exc}. Check that the robot is powered on and reachable "
                f"(ping {host}) and that the URL is right."
            ) from exc
        try:
            iface = self._factory(host, self.config.frequency_hz, list(RECIPE))
        except RuntimeError as exc:
            reason = " ".join(str(exc).split())
            raise DeviceNotFoundError(
                f"the UR controller at {host} refused the RTDE session: {reason}. "
                "Check that it runs PolyScope 3.4 or later (CB3) or 5.x (e-Series)."
            ) from exc
        if not iface.isConnected():
            raise DeviceNotFoundError(f"the UR controller at {host} accepted RTDE but is not streaming data")
        return iface

    def _measure_rate(self) -> float:
        """The controller's output rate from the smallest step over a few fresh packages (a
        poller that misses one package would otherwise see half the rate)."""
        if self.config.frequency_hz > 0:
            rate = self.config.frequency_hz
        else:
            stamps = [self._wait_new_timestamp(None)]
            for _ in range(RATE_STEPS):
                stamps.append(self._wait_new_timestamp(stamps[-1]))
            rate = snap_rate_hz(min(b - a for a, b in itertools.pairwise(stamps)))
        self._last_timestamp = -1.0
        return rate

    def _wait_new_timestamp(self, previous: float | None) -> float:
        iface = self._require()
        deadline = self._now_ns() + int(self.config.first_sample_timeout_s * 1e9)
        while self._now_ns() < deadline:
            ts = float(iface.getTimestamp())
            if previous is None or ts > previous:
                return ts
            time.sleep(self.config.poll_interval_s)
        raise DeviceNotFoundError(
            f"the UR controller at {self.config.host} sent no RTDE data within "
            f"{self.config.first_sample_timeout_s} s"
        )

    def _require(self) -> RtdeReceive:
        if self._iface is None:
            raise DeviceLostError(f"RTDE connection to {self.config.host} is not open; call connect() first")
        return self._iface

    def read(self, timeout_ms: int) -> RobotSample | None:
        """The next fresh package, or None after `timeout_ms`; `DeviceLostError` on a drop."""
        iface = self._require()
        now = self._now_ns()
        deadline = now + timeout_ms * 1_000_000
        if self._last_new_ns == 0:
            self._last_new_ns = now
        while True:
            if not iface.isConnected():
                raise DeviceLostError(f"RTDE connection to {self.config.host} dropped")
            ts = float(iface.getTimestamp())
            now = self._now_ns()
            if ts != self._last_timestamp:
                sample = self._take(iface, ts, now)
                if sample is not None:
                    return sample
                continue  # a newer package arrived while reading: take that one
            if now - self._last_new_ns > self.config.stale_timeout_s * 1e9:
                raise DeviceLostError(
                    f"RTDE data from {self.config.host} stopped (timestamp frozen at {ts:.3f} s "
                    f"for {self.config.stale_timeout_s} s)"
                )
            if now >= deadline:
                return None
            time.sleep(self._pause_s(now, deadline))

    def _pause_s(self, now_ns: int, deadline_ns: int) -> float:
        """Sleep until shortly before the next package is due, then poll finely (saves CPU)."""
        poll = self.config.poll_interval_s
        if self.frequency_hz <= 0 or self._last_sample_ns is None:
            return poll
        # From when the last package was taken (not when we noticed it): a late wake-up does
        # not push the next one later.
        due = self._last_sample_ns + round(1e9 / self.frequency_hz - self.config.early_wake_s * 1e9)
        wake = min(due, deadline_ns)
        return max(poll, (wake - now_ns) / 1e9)

    def _take(self, iface: RtdeReceive, ts: float, receive_ns: int) -> RobotSample | None:
        pose = iface.getActualTCPPose()
        speed = iface.getActualTCPSpeed()
        force = iface.getActualTCPForce()
        if float(iface.getTimestamp()) != ts:
            return None
        self._last_timestamp = ts
        self._last_new_ns = receive_ns
        self._last_sample_ns = self.clock.map(ts, receive_ns)
        return RobotSample(
            controller_time_s=ts,
            receive_ns=receive_ns,
            sample_ns=self._last_sample_ns,
            tcp_pose=_vector6(pose, "actual_TCP_pose"),
            tcp_speed=_vector6(speed, "actual_TCP_speed"),
            tcp_force=_vector6(force, "actual_TCP_force"),
        )

    def reconnect(self) -> None:
        """Redo the RTDE handshake; rebuild the interface if that fails.

        Not while ur-rtde still calls the link connected: its receive thread is then alive and
        blocked on a stalled stream, and `reconnect()` or `disconnect()` would close the socket
        under it (SIGSEGV, seen on a 0.6 s stall). The stream either resumes (nothing to redo)
        or ur-rtde gives up by itself after 2.5 s without data, and the handshake is safe then.
        """
        iface = self._iface
        if iface is not None and iface.isConnected():
            self._await_resume(iface)
            return
        ok = False
        if iface is not None:
            try:
                ok = bool(iface.reconnect()) and iface.isConnected()
            except RuntimeError as exc:
                log.debug("RTDE reconnect failed: %s", exc)
        if not ok:
            self._drop_interface()
            try:
                self._iface = self._build()
            except DeviceNotFoundError as exc:
                raise DeviceLostError(str(exc)) from exc
        self._last_new_ns = 0
        self._last_sample_ns = None
        self._last_timestamp = -1.0

    def _await_resume(self, iface: RtdeReceive) -> None:
        """Watch a stalled but connected stream for up to `stale_timeout_s` (polling finely, so
        no more packages are lost than the stall took)."""
        deadline = self._now_ns() + int(self.config.stale_timeout_s * 1e9)
        while float(iface.getTimestamp()) == self._last_timestamp:
            if not iface.isConnected() or self._now_ns() >= deadline:
                raise DeviceLostError(f"RTDE data from {self.config.host} is still stalled")
            time.sleep(self.config.poll_interval_s)
        log.info("RTDE data from %s resumed", self.config.host)
        self._last_new_ns = 0

    def _drop_interface(self) -> None:
        iface, self._iface = self._iface, None
        if iface is not None:
            try:
                iface.disconnect()
            except RuntimeError as exc:
                log.debug("RTDE disconnect failed: %s", exc)

    def close(self) -> None:
        self._drop_interface()


def query_controller_version(host: str, timeout_s: float = 0.5) -> str:
    """PolyScope's version from the dashboard server (port 29999), or "" if it does not answer.

    Best effort and metadata only: recording needs nothing but RTDE.
    """
    try:
        with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout_s) as sock:
            reader = sock.makefile("rb")
            reader.readline()  # "Connected: Universal Robots Dashboard Server"
            sock.sendall(b"PolyscopeVersion\n")
            line = reader.readline().decode("utf-8", "replace").strip()
            reader.close()
    except OSError:
        return ""
    return line
