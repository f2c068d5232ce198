"""Jogging the TCP from the operator's console (issue 18), always inside the safety envelope.

A `Jogger` owns one control thread that, at the executor's control rate, reads the arm, checks
the same `SafetyEnvelope` the executor uses, and turns the operator's latest request into a
base-frame speedL, or stops the arm:

* `hold(direction)` is valid for the dead-man timeout only; the console renews it on every
  key-repeat event. When it lapses (the key was released, the console hung, died or lost its
  terminal) the thread stops the arm. `step()` is a bounded move of a millimetre or so.
* **Force.** The jog speed is capped by the approach-speed ceiling (`maneuvers.ceilings`), and
  motion into the surface stops at the force from which braking at that speed still stays under
  the force limit (`press_limit_n`): the approach model with the contact threshold replaced by
  that force. The envelope's own force-limit check stays the backstop. After either stop only
  motion away from the surface is allowed until the fingertip is out of contact.
* **Workspace.** A command whose stopping point (the pose after the reaction delay and braking)
  lies outside the box is refused and the arm stopped: the TCP stops inside the box.
* **Faults** (a protective stop, a lost or stale link, any exception, a refused command): the
  arm is stopped (speedStop, else the dashboard's ``stop``), the reason is kept in the status and
  the jogger accepts nothing more; close it, and after clearing the cause open a new one.

Only the control thread talks to the arm, except `stop()`, which takes the arm from it for one
call: one ur-rtde client (or `ArmLink` socket) is never used from two threads at once.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Final, Self

import numpy as np
from numpy.typing import NDArray

from maneuvers.arm import Arm, ArmState, Vector6, normal_force_n, refusal_reason
from maneuvers.ceilings import MAX_ACCEL_MPS2, ApproachModel, approach_model, check_executor
from maneuvers.errors import ManeuverError, SafetyError
from maneuvers.executor import ExecutorConfig, covering_force_lag
from maneuvers.safety import SafetyEnvelope, SafetyLimits, ViolationKind
from recorder.limits import STALE_CEILING_S, ceiling_message
from schemas.rotations import rotvec_to_matrix

__all__ = ["MAX_STEP_M", "JogConfig", "JogStatus", "Jogger", "check_jog", "press_limit_n"]

_log = logging.getLogger(__name__)

#: A step is a tap's worth of motion; larger moves are holds, which need the dead-man.
MAX_STEP_M: Final = 0.01
#: The dead-man may not outlast the envelope's longest allowed controller silence.
DEADMAN_RANGE_S: Final = (0.02, STALE_CEILING_S)
#: Below this TCP speed the arm counts as at rest (the emulator and a UR10 at rest: < 0.1 mm/s).
AT_REST_MPS: Final = 5e-4
#: A direction counts as "away from the surface" with at least this component against the normal.
_AWAY_MIN: Final = 1e-6
#: How long `stop()` waits for the control thread to hand over the arm before using the dashboard.
_STOP_WAIT_S: Final = 0.1
_NUMBER: Final = re.compile(r"[-+]?\d+(\.\d+)?")
_JOIN_S: Final = 2.0


@dataclass(frozen=True, kw_only=True)
class JogConfig:
    """How the jogger moves; the control rate and the limits are the executor configuration's."""

    speed_mps: float = 0.005  # a held key: slow enough to stop a few mm above an object by eye
    step_m: float = 0.001  # a tapped key
    deadman_s: float = 0.25  # a hold lapses this long after its last renewal
    accel_mps2: float = 0.5  # speedL ramp: 5 mm/s within 10 ms
    decel_mps2: float = 2.0  # speedStop; at least the executor's stop_decel_mps2 (check_jog)
    step_tolerance_m: float = 5e-5  # a step has arrived this close to its target

    def __post_init__(self) -> None:
        for name in ("speed_mps", "step_m", "deadman_s", "accel_mps2", "decel_mps2", "step_tolerance_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ManeuverError(f"jog.{name} must be positive, got {value!r}.")
        lo, hi = DEADMAN_RANGE_S
        if not lo <= self.deadman_s <= hi:
            raise SafetyError(
                f"jog.deadman_s: {self.deadman_s:g} s is outside {lo:g}..{hi:g} s (a lapsed hold "
                "must stop the arm before the envelope would call the link lost)."
            )
        bounded = (
            ("step_m", "m", MAX_STEP_M, "a step is a tap; hold the key for longer moves"),
            ("accel_mps2", "m/s²", MAX_ACCEL_MPS2, "the controller's protective braking"),
            ("decel_mps2", "m/s²", MAX_ACCEL_MPS2, "the controller's protective braking"),
        )
        for name, unit, ceiling, why in bounded:
            value = getattr(self, name)
            if value > ceiling:
                raise SafetyError(ceiling_message(f"jog.{name}", value, unit, ceiling, why) + ".")
        if self.step_tolerance_m >= self.step_m / 2:
            raise ManeuverError(
                f"jog.step_tolerance_m {self.step_tolerance_m:g} m must be below half the step "
                f"{self.step_m:g} m."
            )


def check_jog(config: JogConfig, executor: ExecutorConfig) -> None:
    """Raise `SafetyError` if jogging at `config` could press past the force limit, outrun the
    envelope or brake more gently than the executor: the jog speed is under the approach-speed
    ceiling of `executor` (docs/safety.md) and its speed limit."""
    check_executor(executor)
    model = approach_model(executor)
    ceiling = model.ceiling_mps
    if config.speed_mps > ceiling:
        raise SafetyError(
            f"jog.speed_mps: {config.speed_mps:g} m/s exceeds the approach-speed ceiling {ceiling:.4f} m/s "
            f"(at {config.speed_mps:g} m/s the fingertip could press "
            f"{model.peak_force_n(config.speed_mps):.0f} N: {model.describe()})."
        )
    if config.speed_mps > executor.safety.max_speed_mps:
        raise SafetyError(
            f"jog.speed_mps: {config.speed_mps:g} m/s exceeds the speed limit "
            f"{executor.safety.max_speed_mps} m/s."
        )
    if config.decel_mps2 < executor.stop_decel_mps2:
        raise SafetyError(
            f"jog.decel_mps2: {config.decel_mps2:g} m/s² is below the executor's stop deceleration "
            f"{executor.stop_decel_mps2:g} m/s² (the approach model brakes at least that hard)."
        )


def press_limit_n(model: ApproachModel, speed_mps: float) -> float:
    """The force at which motion into the surface at `speed_mps` must stop so that the force
    limit holds: the approach model's overshoot past its threshold, taken off the limit."""
    overshoot = model.peak_force_n(speed_mps) - model.contact_threshold_n
    return model.max_force_n - overshoot


@dataclass(frozen=True, slots=True, kw_only=True)
class JogStatus:
    """What the console shows; a snapshot, replaced once per control cycle."""

    stamp_ns: int  # host monotonic time of the state it shows
    pose: Vector6  # the TCP, base frame
    tcp_speed: Vector6  # the TCP's twist, base frame
    normal_force_n: float
    contact: bool  # the force is above the executor's contact threshold
    moving: bool  # the TCP moves (faster than AT_REST_MPS)
    jogging: bool  # a hold or a step is being driven (a speedL is in force)
    lift_only: bool  # after a force stop: only motion away from the surface until out of contact
    reason: str  # the last refusal or stop ("" if none yet; kept: `reason_ns` says when)
    reason_ns: int  # host monotonic time `reason` was given (0: none yet)
    fault: str  # why the jogger stopped for good ("" while it runs)
    running: bool  # the jogger accepts requests

    @property
    def speed_mps(self) -> float:
        """The TCP's linear speed."""
        return math.hypot(*self.tcp_speed[:3])


@dataclass(frozen=True, slots=True)
class _Hold:
    direction: NDArray[np.float64]
    speed_mps: float
    expires_ns: int


@dataclass(frozen=True, slots=True)
class _Step:
    direction: NDArray[np.float64]
    target_m: NDArray[np.float64]
    speed_mps: float
    deadline_ns: int


_Request = _Hold | _Step


class _FaultError(ManeuverError):
    """The envelope or the controller ended jogging (the message says why)."""

    def __init__(self, message: str, *, halt: bool) -> None:
        super().__init__(message)
        self.halt = halt  # the control link is not to be trusted: stop through the dashboard


class Jogger:
    """Jogs `arm` inside `limits` (a plan's `ExecutorConfig`, or just its `SafetyLimits`).

    The constructor prepares the arm (the control program running, the watchdog armed), reads it
    once and starts the control thread (`start=False`: tests drive `run_cycle()` themselves).
    `hold`, `release`, `step`, `stop`, `status` and `close` may be called from any thread."""

    def __init__(
        self,
        arm: Arm,
        limits: ExecutorConfig | SafetyLimits,
        config: JogConfig | None = None,
        *,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
        start: bool = True,
    ) -> None:
        self.config = config or JogConfig()
        executor = limits if isinstance(limits, ExecutorConfig) else _executor_of(limits)
        self.executor = covering_force_lag(executor, arm)  # a wrist sensor's lag is in the model
        check_jog(self.config, self.executor)
        self.arm = arm
        self._clock_ns = clock_ns
        self._sleep = sleep
        self._model = approach_model(self.executor)
        self._envelope = SafetyEnvelope(self.executor.safety, self.executor.period_s)
        self._period_ns = round(self.executor.period_s * 1e9)
        # The request and the status. Re-entrant: a console's SIGHUP handler calls stop() in the
        # main thread, which may be inside hold() at that moment.
        self._lock = threading.RLock()
        self._arm_lock = threading.RLock()  # one arm call at a time (stop() may come from any thread)
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._request: _Request | None = None
        self._commanding = False  # a speedL of ours is in force
        self._lift_only = False
        self._reason = ""
        self._reason_ns = 0
        self._fault = ""
        self._last_controller_s: float | None = None
        self._deadline_ns = 0
        with self._arm_lock:
            arm.prepare()
            first = arm.read()
        self._status = self._snapshot(first)
        if start:
            self.start()

    # ---- the console's calls -----------------------------------------------------------------

    def start(self) -> None:
        """Start the control thread (the constructor does, unless told not to)."""
        if self._thread is not None:
            return
        self._deadline_ns = self._clock_ns()
        self._thread = threading.Thread(target=self._run, name="jogger", daemon=True)
        self._thread.start()

    def hold(self, axis_direction: Sequence[float], speed_mps: float | None = None) -> bool:
        """Move along the base-frame `axis_direction` (normalised) at `speed_mps` (the config's by
        default) for the next `deadman_s`: call it again, at least that often, to keep moving.
        False if the jogger has stopped for good (see `status().fault`)."""
        direction = _unit(axis_direction)
        speed = self._speed(speed_mps)
        with self._lock:
            if not self._accepting():
                return False
            expires = self._clock_ns() + round(self.config.deadman_s * 1e9)
            self._request = _Hold(direction, speed, expires)
        return True

    def release(self) -> None:
        """End the hold (or step): the control thread stops the arm in its next cycle."""
        with self._lock:
            self._request = None

    def step(self, axis_direction: Sequence[float], distance_m: float | None = None) -> bool:
        """Move `distance_m` (the config's step by default, at most `MAX_STEP_M`) along the
        base-frame `axis_direction` from the current pose, at the jog speed. Raises `SafetyError`
        if the target lies outside the workspace; False if the jogger has stopped for good."""
        direction = _unit(axis_direction)
        distance = self.config.step_m if distance_m is None else float(distance_m)
        if not (math.isfinite(distance) and distance > 0):
            raise ManeuverError(f"A jog step must be a positive distance, got {distance_m!r}.")
        if distance > MAX_STEP_M:
            raise SafetyError(
                ceiling_message("The jog step", distance, "m", MAX_STEP_M, "hold the key instead") + "."
            )
        with self._lock:
            if not self._accepting():
                return False
            start = np.asarray(self._status.pose[:3], dtype=np.float64)
        target = start + direction * distance
        try:
            self._envelope.check_pose(target.tolist(), "step target")  # pure: safe off the thread
        except SafetyError as exc:
            self._note(str(exc))
            raise
        speed = self.config.speed_mps
        deadline = self._clock_ns() + round((3.0 * distance / speed + 1.0) * 1e9)
        with self._lock:
            self._request = _Step(direction, target, speed, deadline)
        return True

    def stop(self) -> None:
        """Cancel any request and stop the arm now, from any thread (the console's SIGHUP or exit
        handler): speedStop from this thread, the dashboard's ``stop`` if the arm is busy or
        refuses. Jogging can go on afterwards."""
        with self._lock:
            self._request = None
        if not self._arm_lock.acquire(timeout=_STOP_WAIT_S):
            _log.error("the jog thread holds the arm: stopping it through the dashboard")
            self.arm.halt()
            return
        try:
            self._stop_arm()
        except Exception as exc:  # a refused or failed stop: the dashboard's, and jogging ends
            self._failed(f"stopping failed: {exc}", halt=True)
        finally:
            self._arm_lock.release()

    def status(self) -> JogStatus:
        """The latest snapshot (never waits for the control thread's cycle)."""
        with self._lock:
            return self._status

    def close(self) -> None:
        """Stop the control thread (it stops the arm as it ends) and wait for it (idempotent)."""
        self._closing.set()
        with self._lock:
            self._request = None
        thread = self._thread
        if thread is None or thread is threading.current_thread():
            self._final_stop()
        else:
            thread.join(_JOIN_S)
            if thread.is_alive():
                _log.error("the jog thread did not end within %g s: stopping through the dashboard", _JOIN_S)
                self.arm.halt()
        with self._lock:
            self._status = dataclasses.replace(self._status, running=False, jogging=False)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ---- the control thread ------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._closing.is_set() and not self._fault:
                self.run_cycle()
        finally:
            self._final_stop()  # whatever ended the loop, the arm is left at rest

    def run_cycle(self) -> JogStatus:
        """One control cycle: wait for the controller's next state, check it, act on the request.
        Never raises: a failure stops the arm and becomes `fault`."""
        if self._fault:
            return self.status()
        try:
            self._wait()
            with self._arm_lock:
                state = self._read()
                self._act(state, self._take_request())
        except Exception as exc:  # never leave the arm moving: stop, then report
            halt = exc.halt if isinstance(exc, _FaultError) else False
            self._failed(str(exc) if isinstance(exc, _FaultError) else f"{type(exc).__name__}: {exc}", halt)
            return self.status()
        except BaseException:  # Ctrl-C where a caller drives the cycles itself: stop, then go on up
            self._emergency_stop(halt=False)
            raise
        snapshot = self._snapshot(state)
        with self._lock:
            self._status = snapshot
        return snapshot

    def _wait(self) -> None:
        """Until a quarter period before the next deadline; `_read` then waits for the
        controller's next state, so each cycle acts on fresh data (as the executor's)."""
        self._deadline_ns += self._period_ns
        now = self._clock_ns()
        if self._deadline_ns < now - self._period_ns:  # far behind (a stall): re-anchor, never burst
            self._deadline_ns = now
        delay = (self._deadline_ns - self._period_ns // 4 - now) * 1e-9
        if delay > 0:
            self._sleep(delay)

    def _read(self) -> ArmState:
        previous = self._last_controller_s
        state = self.arm.read_new(previous, self._deadline_ns + self._period_ns, self.executor.poll_s)
        if state.controller_time_s != previous:
            self._deadline_ns = state.stamp_ns  # lock onto the controller's phase
        self._last_controller_s = state.controller_time_s
        return state

    def _take_request(self) -> _Request | None:
        """The request in force; a hold past its dead-man is dropped here."""
        now = self._clock_ns()
        with self._lock:
            request = self._request
            if isinstance(request, _Hold) and now > request.expires_ns:
                self._request = request = None
                lapsed = True
            else:
                lapsed = False
        if lapsed:
            self._note(f"dead-man: the hold was not renewed within {self.config.deadman_s:g} s")
        return request

    def _act(self, state: ArmState, request: _Request | None) -> None:
        violation = self._envelope.check_state(state)
        if violation is not None and violation.kind in (
            ViolationKind.PROTECTIVE_STOP,
            ViolationKind.CONNECTION_LOST,
        ):
            # The controller keeps the last speedL when the link drops: stop it another way too.
            raise _FaultError(violation.message, halt=violation.kind is ViolationKind.CONNECTION_LOST)
        force = normal_force_n(state.tcp_pose, state.tcp_force)
        breach = violation is not None and violation.kind is ViolationKind.FORCE_LIMIT
        if breach:
            assert violation is not None
            self._lift_only = True
            self._note(f"force limit: {violation.message}")
        elif self._lift_only and force < self.executor.force.contact_threshold_n:
            self._lift_only = False
            _log.info("out of contact: jogging towards the surface is allowed again")
        outside = (
            violation.message if violation is not None and violation.kind is ViolationKind.WORKSPACE else None
        )
        twist, refused = (None, None) if request is None else self._twist(state, request, force, outside)
        if refused is not None:
            assert request is not None
            if not (breach and self._lift_only):  # this cycle's breach is the reason to show
                self._note(refused)
            if isinstance(request, _Step):
                self._finish(request, None)  # a tap is one-shot: refused means dropped
        if twist is None:
            self._halt_motion(state)
        else:
            self._drive(twist)

    def _twist(
        self, state: ArmState, request: _Request, force: float, outside: str | None
    ) -> tuple[NDArray[np.float64] | None, str | None]:
        """The base-frame twist for `request` in this state, or None with why it is refused (or
        with None: a step arrived)."""
        velocity = self._velocity(state, request)
        if velocity is None:
            return None, None
        if outside is not None:
            return None, outside
        speed = float(np.linalg.norm(velocity))
        direction = velocity / speed
        normal = rotvec_to_matrix(state.tcp_pose[3:])[:, 2]  # the sensor's z: into the surface
        into = float(direction @ normal)
        if self._lift_only and into > -_AWAY_MIN:
            return None, "force limit: only motion away from the surface until out of contact"
        actual_in = float(np.asarray(state.tcp_speed[:3]) @ normal)
        press_at = press_limit_n(self._model, max(0.0, into * speed, actual_in))
        if into > 0 and force >= press_at:
            self._lift_only = True
            return None, (
                f"force limit: {force:.2f} N; pressing further could pass {self._model.max_force_n:g} N "
                f"(stops at {press_at:.2f} N)"
            )
        twist, violation = self._envelope.limit_twist(np.concatenate([velocity, np.zeros(3)]), state.tcp_pose)
        where = self._stops_outside(state, twist[:3])
        if where is None and violation is not None:
            where = violation.message
        if where is not None:
            return None, f"would leave the workspace: {where}"
        return twist, None

    def _velocity(self, state: ArmState, request: _Request) -> NDArray[np.float64] | None:
        if isinstance(request, _Hold):
            return request.direction * request.speed_mps
        error = request.target_m - np.asarray(state.tcp_pose[:3], dtype=np.float64)
        distance = float(np.linalg.norm(error))
        if distance < self.config.step_tolerance_m:
            self._finish(request, None)
            return None
        if self._clock_ns() > request.deadline_ns:
            self._finish(request, f"the step did not arrive in time ({distance * 1e3:.2f} mm short)")
            return None
        # Slow down proportionally near the target; a gain of 0.3 per reaction delay never
        # overshoots a lagging arm, and keeps the stopping point short of the target.
        speed = min(request.speed_mps, 0.3 * distance / self._model.delay_s)
        return error / distance * speed

    def _stops_outside(self, state: ArmState, velocity: NDArray[np.float64]) -> str | None:
        """Where the TCP would stop outside the box: commanded now (or still moving as it is),
        reacting after the model's delay and braking at the gentler of ramp and stop."""
        brake = min(self.config.accel_mps2, self.config.decel_mps2)
        position = np.asarray(state.tcp_pose[:3], dtype=np.float64)
        for v in (velocity, np.asarray(state.tcp_speed[:3], dtype=np.float64)):
            ahead = position + v * self._model.delay_s + v * float(np.linalg.norm(v)) / (2.0 * brake)
            where = self.executor.safety.outside(ahead.tolist())
            if where is not None:
                return where
        return None

    def _finish(self, request: _Request, reason: str | None) -> None:
        with self._lock:
            if self._request is request:
                self._request = None
        if reason is not None:
            self._note(reason)

    def _drive(self, twist: NDArray[np.float64]) -> None:
        if not self.arm.speed(twist.tolist(), self.config.accel_mps2):
            raise _FaultError(
                f"The controller refused speedL: {refusal_reason(self.arm.read())}.", halt=False
            )
        if not self._commanding:
            _log.debug("jogging at %s m/s", np.round(twist[:3], 4).tolist())
        self._commanding = True

    def _halt_motion(self, state: ArmState) -> None:
        """No motion this cycle: stop ours at once, and anything still moving."""
        if self._commanding or float(np.linalg.norm(state.tcp_speed[:3])) > AT_REST_MPS:
            self._stop_arm()

    def _stop_arm(self) -> None:
        """speedStop; a controller that refuses it is stopped through the dashboard."""
        self._commanding = False
        if not self.arm.stop(self.config.decel_mps2):
            halted = self.arm.halt()
            raise _FaultError(
                "The controller refused speedStop; the program was "
                + ("stopped through the dashboard." if halted else "NOT stopped: stop the arm now."),
                halt=False,
            )

    def _failed(self, message: str, halt: bool) -> None:
        _log.error("jogging stopped: %s", message)
        now = self._clock_ns()
        with self._lock:
            self._request = None
            self._fault = message
            self._reason, self._reason_ns = message, now
            self._status = dataclasses.replace(
                self._status, fault=message, reason=message, reason_ns=now, running=False, jogging=False
            )
        self._emergency_stop(halt)

    def _emergency_stop(self, halt: bool) -> None:
        """speedStop, else (or when the link cannot be trusted) the dashboard's stop."""
        self._commanding = False
        with self._arm_lock:
            stopped = False
            if not halt:
                try:
                    stopped = self.arm.stop(self.config.decel_mps2)
                except Exception as exc:  # the control link may be gone: try the other way
                    _log.error("speedStop failed: %s", exc)
            if not stopped and not self.arm.halt():
                _log.error("stopping the program through the dashboard failed: stop the arm now")

    def _final_stop(self) -> None:
        if self._fault:
            return  # already stopped by `_failed`
        try:
            with self._arm_lock:
                self._stop_arm()
        except Exception as exc:
            self._failed(f"stopping at the end failed: {exc}", halt=True)

    # ---- helpers -----------------------------------------------------------------------------

    def _accepting(self) -> bool:
        return not self._fault and not self._closing.is_set()

    def _speed(self, speed_mps: float | None) -> float:
        if speed_mps is None:
            return self.config.speed_mps
        speed = float(speed_mps)
        if not (math.isfinite(speed) and speed > 0):
            raise ManeuverError(f"A jog speed must be positive, got {speed_mps!r}.")
        ceiling = min(self._model.ceiling_mps, self.executor.safety.max_speed_mps)
        if speed > ceiling:
            raise SafetyError(
                f"The jog speed {speed:g} m/s exceeds the approach-speed ceiling {ceiling:.4f} m/s "
                f"({self._model.describe()})."
            )
        return speed

    def _note(self, reason: str) -> None:
        now = self._clock_ns()
        with self._lock:
            # Log each kind of reason once, not each cycle's figures (a held key repeats it).
            changed = _NUMBER.sub("#", reason) != _NUMBER.sub("#", self._reason)
            self._reason, self._reason_ns = reason, now
            self._status = dataclasses.replace(self._status, reason=reason, reason_ns=now)  # shown at once
        if changed:
            _log.warning("jog: %s", reason)

    def _snapshot(self, state: ArmState) -> JogStatus:
        force = normal_force_n(state.tcp_pose, state.tcp_force)
        speed = float(np.linalg.norm(state.tcp_speed[:3]))
        with self._lock:
            reason, reason_ns, fault = self._reason, self._reason_ns, self._fault
        return JogStatus(
            stamp_ns=state.stamp_ns,
            pose=state.tcp_pose,
            tcp_speed=state.tcp_speed,
            normal_force_n=force,
            contact=force > self.executor.force.contact_threshold_n,
            moving=speed > AT_REST_MPS,
            jogging=self._commanding,
            lift_only=self._lift_only,
            reason=reason,
            reason_ns=reason_ns,
            fault=fault,
            running=not fault and not self._closing.is_set(),
        )


def _executor_of(limits: SafetyLimits) -> ExecutorConfig:
    """The executor defaults under `limits` (the moves' speed within its speed limit)."""
    return ExecutorConfig(safety=limits, move_speed_mps=min(0.05, limits.max_speed_mps))


def _unit(direction: Sequence[float]) -> NDArray[np.float64]:
    v = np.asarray(direction, dtype=np.float64)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) else math.nan
    if not (math.isfinite(norm) and norm > 1e-9):
        raise ManeuverError(f"A jog direction must be a non-zero base-frame (x, y, z), got {direction!r}.")
    return v / norm
