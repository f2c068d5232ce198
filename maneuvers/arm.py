"""The arm behind a small protocol, and ur-rtde's control and receive interfaces implementing it.

Frames: poses are [x y z rx ry rz] in the base frame (rotation vector). The sensor frame is the
TCP frame; its z axis is the fingertip's outward normal. `actual_TCP_force` is the environment's
force on the tool in the base frame, so pressing on a surface below gives +Fz, and the normal force
is the component of the force against the sensor's z axis.

A lost control connection is fatal for the trial: ur-rtde's own reconnect of the control
interface has crashed the process (docs/hardware.md §6), so nothing here ever calls it,
and the CLI drives the arm from a child process it supervises (`maneuvers.arm_link`).

The controller's RTDE watchdog is armed on every `prepare()`: the control program stops when no
command or kick has reached the controller for 1/`watchdog_hz` s, whatever happened to this
process. Reads kick it, so a client that keeps reading keeps it fed; blocking commands are kept
shorter than its timeout (a stop decelerates at least fast enough to finish within half of it).
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import rtde_control  # untyped: kept behind the Arm protocol
import rtde_receive
from numpy.typing import NDArray

from maneuvers.errors import ArmConnectionError
from schemas.closing import ConnectsOnEnter
from schemas.rotations import rotvec_to_matrix

_log = logging.getLogger(__name__)

Vector6 = tuple[float, float, float, float, float, float]

DASHBOARD_PORT = 29999  # fixed by the controller

#: The receive recipe the executor needs (every name is a standard RTDE output).
RECEIVE_VARIABLES = (
    "timestamp",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "safety_status_bits",
    "runtime_state",
)


def sensor_to_base(
    twist: Sequence[float] | NDArray[np.float64], pose: Sequence[float]
) -> NDArray[np.float64]:
    """A sensor-frame twist [v w] expressed in the base frame (the TCP is the reference point)."""
    rot = rotvec_to_matrix(pose[3:6])
    t = np.asarray(twist, dtype=np.float64)
    return np.concatenate([rot @ t[:3], rot @ t[3:6]])


def base_to_sensor(
    twist: Sequence[float] | NDArray[np.float64], pose: Sequence[float]
) -> NDArray[np.float64]:
    """A base-frame twist expressed in the sensor frame."""
    rot = rotvec_to_matrix(pose[3:6])
    t = np.asarray(twist, dtype=np.float64)
    return np.concatenate([rot.T @ t[:3], rot.T @ t[3:6]])


def normal_force_n(pose: Sequence[float], force: Sequence[float]) -> float:
    """The pressing force along the fingertip's normal (positive when in contact)."""
    normal = rotvec_to_matrix(pose[3:6])[:, 2]
    return -float(normal @ np.asarray(force[:3], dtype=np.float64))


def offset_along_normal(pose: Sequence[float], distance_m: float) -> Vector6:
    """The pose moved by `distance_m` along the sensor normal (negative: away from the surface)."""
    normal = rotvec_to_matrix(pose[3:6])[:, 2]
    p = np.asarray(pose[:3], dtype=np.float64) + distance_m * normal
    return (float(p[0]), float(p[1]), float(p[2]), float(pose[3]), float(pose[4]), float(pose[5]))


@dataclass(frozen=True, slots=True)
class ArmState:
    """One read of the arm, stamped with the host monotonic clock."""

    stamp_ns: int
    controller_time_s: float
    tcp_pose: Vector6
    tcp_speed: Vector6
    tcp_force: Vector6
    safety_status_bits: int
    connected: bool
    program_running: bool = True


def refusal_reason(state: ArmState) -> str:
    """Why the controller refused a command, as far as its state shows: ur-rtde refuses when the
    program is not running, on a protective or emergency stop (the envelope names those), and when
    the script does not answer ready within about 3 s (docs/hardware.md)."""
    if not state.program_running:
        return (
            "its control program is not running (stopped on the pendant, or by the RTDE watchdog "
            "when the host's commands stopped coming)"
        )
    return "its control program did not answer ready in time (ur-rtde waits about 3 s)"


class Arm(Protocol):
    """What the executor needs from an arm. Commands return False when the controller refuses."""

    def read(self) -> ArmState:
        """The latest state."""
        ...

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        """The first state whose controller time differs from `previous_controller_s`, looking
        every `poll_s`; the latest one at `until_ns` (monotonic) if none came."""
        ...

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        """Start or update a base-frame TCP velocity (speedL)."""
        ...

    def stop(self, decel_mps2: float) -> bool:
        """Decelerate to rest (speedStop)."""
        ...

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        """Start a linear move to `pose` without waiting (moveL, asynchronous)."""
        ...

    def stop_move(self, decel_mps2: float) -> None:
        """Abort a move started by `move` (stopL)."""
        ...

    def zero_force_sensor(self) -> bool:
        """Take the current force reading as zero (out of contact, at rest)."""
        ...

    def halt(self) -> bool:
        """Stop the arm without the control link (it may be gone): True if the robot confirmed."""
        ...

    def prepare(self) -> None:
        """Ready for a maneuver: the control program running and the watchdog armed."""
        ...


class DelegatingArm:
    """An `Arm` that hands every call to `arm`: a wrapper overrides only what it changes."""

    def __init__(self, arm: Arm) -> None:
        self.arm = arm

    @property
    def force_lag_s(self) -> float:
        """How late the wrapped arm reports a force (a wrist sensor's lag must survive any wrapper:
        maneuvers.executor.covering_force_lag reads it)."""
        return float(getattr(self.arm, "force_lag_s", 0.0))

    def read(self) -> ArmState:
        return self.arm.read()

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        return self.arm.read_new(previous_controller_s, until_ns, poll_s)

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        return self.arm.speed(twist, accel_mps2)

    def stop(self, decel_mps2: float) -> bool:
        return self.arm.stop(decel_mps2)

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        return self.arm.move(pose, speed_mps, accel_mps2)

    def stop_move(self, decel_mps2: float) -> None:
        self.arm.stop_move(decel_mps2)

    def zero_force_sensor(self) -> bool:
        return self.arm.zero_force_sensor()

    def halt(self) -> bool:
        return self.arm.halt()

    def prepare(self) -> None:
        self.arm.prepare()


def dashboard_stop(host: str, timeout_s: float) -> bool:
    """Stop the running program through the dashboard server (port 29999): True if the
    controller answered ``Stopped``. Needs neither the RTDE link nor ur-rtde."""
    try:
        with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout_s) as sock:
            reader = sock.makefile("r", encoding="utf-8", newline="\n")
            reader.readline()  # the welcome line
            sock.sendall(b"stop\n")
            reply = reader.readline().strip()
    except OSError as exc:
        _log.error("stopping the arm through the dashboard at %s failed: %s", host, exc)
        return False
    if reply != "Stopped":
        _log.error("the dashboard at %s answered %r to stop", host, reply)
        return False
    _log.warning("stopped the program on %s through the dashboard server", host)
    return True


def _vector6(values: Sequence[float]) -> Vector6:
    v = [float(x) for x in values]
    if len(v) != 6:
        raise ArmConnectionError(f"The controller sent a {len(v)}-element vector where 6 were expected.")
    return (v[0], v[1], v[2], v[3], v[4], v[5])


#: The controller stops the program 1/f s after our last write. In this process the writes come
#: from the caller's reads and commands, and a loaded 2-core machine starves a busy Python process
#: for 100 ms and more: 4 Hz, the 0.25 s the envelope allows without fresh state
#: (`SafetyLimits.stale_after_s`). The CLI's arm process (`maneuvers.arm_link`) is light, kicks
#: by itself while its parent talks, and uses 10 Hz.
DEFAULT_WATCHDOG_HZ = 4.0
MAX_STOP_DECEL_MPS2 = 10.0  # ur-rtde's own default for speedStop / stopL
_RUNTIME_PLAYING = 2
_START_TIMEOUT_S = 5.0


def stop_decel_mps2(requested_mps2: float, speed_mps: float, within_s: float) -> float:
    """The deceleration that brings `speed_mps` to rest within `within_s`, never gentler than
    requested, never above ur-rtde's default: a blocking stop must not outlast the watchdog."""
    return min(MAX_STOP_DECEL_MPS2, max(requested_mps2, speed_mps / within_s))


class UrArm(ConnectsOnEnter):
    """A UR arm through ur-rtde 1.6.5. The constructor does no I/O; `connect()` does."""

    def __init__(
        self,
        host: str,
        *,
        frequency_hz: float = 125.0,
        halt_timeout_s: float = 1.0,
        watchdog_hz: float | None = DEFAULT_WATCHDOG_HZ,
    ) -> None:
        if watchdog_hz is not None and not (math.isfinite(watchdog_hz) and 1.0 <= watchdog_hz <= 500.0):
            raise ArmConnectionError(f"watchdog_hz must be within 1..500 Hz, got {watchdog_hz!r}.")
        self.host = host
        self.frequency_hz = frequency_hz
        self.halt_timeout_s = halt_timeout_s
        self.watchdog_hz = watchdog_hz
        self._control: Any = None
        self._receive: Any = None
        self._last_write_ns = 0

    def connect(self) -> None:
        """Open the receive and control interfaces (uploads the control script)."""
        try:
            self._receive = rtde_receive.RTDEReceiveInterface(
                self.host, self.frequency_hz, list(RECEIVE_VARIABLES)
            )
            self._control = rtde_control.RTDEControlInterface(self.host, self.frequency_hz)
        except RuntimeError as exc:
            self.close()
            raise ArmConnectionError(
                f"Could not connect to the UR controller at {self.host}: {exc}. Check that the arm "
                "is powered, in remote control, and reachable."
            ) from exc
        _log.info("connected to the UR controller at %s", self.host)
        self.prepare()

    def prepare(self) -> None:
        """Restart the control program if it stopped (the watchdog stops it whenever this client
        goes quiet, e.g. between trials), then arm the watchdog."""
        control, receive = self._require()
        try:
            if int(receive.getRuntimeState()) != _RUNTIME_PLAYING and not self._safety_stopped(receive):
                _log.info("the control program is not running: uploading it again")
                self._start_program(control)
            if self.watchdog_hz is not None and not control.setWatchdog(self.watchdog_hz):
                # The program was stopping as we looked (the RTDE runtime state lags a stop, e.g.
                # the watchdog's between trials): start it again once; then it must arm.
                if self._safety_stopped(receive):
                    raise ArmConnectionError(f"The controller at {self.host} is in a protective stop.")
                _log.info("the watchdog did not arm: the control program had stopped; uploading it again")
                self._start_program(control)
                if not control.setWatchdog(self.watchdog_hz):
                    raise ArmConnectionError(
                        f"The controller at {self.host} refused to arm the RTDE watchdog."
                    )
        except RuntimeError as exc:
            raise ArmConnectionError(f"Preparing the arm at {self.host} failed: {exc}.") from exc
        self._wrote()

    def _start_program(self, control: Any) -> None:
        """Upload the control program and wait until the control interface sees it running."""
        control.reuploadScript()
        deadline = time.monotonic() + _START_TIMEOUT_S
        # The control interface's own state stream must see it too: its commands check it.
        while not control.isProgramRunning():
            if time.monotonic() > deadline:
                raise ArmConnectionError(
                    f"The control program on {self.host} did not start within "
                    f"{_START_TIMEOUT_S:.0f} s; check the teach pendant."
                )
            time.sleep(0.005)

    @staticmethod
    def _safety_stopped(receive: Any) -> bool:
        # Protective or emergency stop: the program is paused on purpose; never restart it.
        return bool(int(receive.getSafetyStatusBits()) & ((1 << 2) | (1 << 7)))

    def _wrote(self) -> None:
        self._last_write_ns = time.monotonic_ns()

    def _kick_due(self) -> bool:
        if self.watchdog_hz is None:
            return False
        return time.monotonic_ns() - self._last_write_ns > 0.25e9 / self.watchdog_hz

    def kick(self) -> None:
        """Feed the controller's watchdog if a quarter of its timeout has passed since our last write."""
        control, _ = self._require()
        if self._kick_due() and control.isConnected():
            control.kickWatchdog()
            self._wrote()

    def _require(self) -> tuple[Any, Any]:
        if self._control is None or self._receive is None:
            raise ArmConnectionError(f"The arm at {self.host} is not connected; call connect() first.")
        return self._control, self._receive

    def read(self) -> ArmState:
        control, receive = self._require()
        connected = bool(control.isConnected()) and bool(receive.isConnected())
        if connected:
            self.kick()
        return ArmState(
            stamp_ns=time.monotonic_ns(),
            controller_time_s=float(receive.getTimestamp()),
            tcp_pose=_vector6(receive.getActualTCPPose()),
            tcp_speed=_vector6(receive.getActualTCPSpeed()),
            tcp_force=_vector6(receive.getActualTCPForce()),
            safety_status_bits=int(receive.getSafetyStatusBits()),
            connected=connected,
            program_running=connected and int(receive.getRuntimeState()) == 2,
        )

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        while True:
            state = self.read()
            if state.controller_time_s != previous_controller_s or state.stamp_ns >= until_ns:
                return state
            time.sleep(poll_s)

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        control, _ = self._require()
        self._wrote()
        return bool(control.speedL([float(v) for v in twist], accel_mps2, 0.0))

    def _decel(self, receive: Any, decel_mps2: float) -> float:
        if self.watchdog_hz is None:
            return decel_mps2
        speed = float(np.linalg.norm(np.asarray(receive.getActualTCPSpeed()[:3], dtype=np.float64)))
        return stop_decel_mps2(decel_mps2, speed, 0.5 / self.watchdog_hz)

    def stop(self, decel_mps2: float) -> bool:
        control, receive = self._require()
        decel = self._decel(receive, decel_mps2)
        self._wrote()
        return bool(control.speedStop(decel))

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        control, _ = self._require()
        self._wrote()
        return bool(control.moveL([float(v) for v in pose], speed_mps, accel_mps2, True))

    def stop_move(self, decel_mps2: float) -> None:
        control, receive = self._require()
        decel = self._decel(receive, decel_mps2)
        self._wrote()
        control.stopL(decel, False)

    def zero_force_sensor(self) -> bool:
        control, _ = self._require()
        self._wrote()
        return bool(control.zeroFtSensor())

    def halt(self) -> bool:
        """Stop the program through the dashboard server (port 29999), a connection of its own:
        after a lost RTDE link the controller would otherwise keep the last speedL forever."""
        return dashboard_stop(self.host, self.halt_timeout_s)

    def close(self) -> None:
        """Stop the control script and close both interfaces (idempotent)."""
        control, receive = self._control, self._receive
        self._control = self._receive = None
        if control is not None:
            try:
                if control.isConnected():
                    control.stopScript()
                control.disconnect()
            except RuntimeError as exc:
                _log.warning("closing the control interface failed: %s", exc)
        if receive is not None:
            try:
                receive.disconnect()
            except RuntimeError as exc:
                _log.warning("closing the receive interface failed: %s", exc)
