"""Runs one maneuver on an arm: move to start, zero the force, approach, settle, the profile, retract.

Every control cycle (paced by the controller's state stream, with absolute deadlines as the
fallback) reads the arm, checks the safety envelope, computes the sensor-frame twist (profile +
path correction + normal-force correction + curved-surface feedforward), turns it into the base
frame with the current TCP pose, limits it, sends it (speedL) and reports a `CycleRecord`.
A force-limit breach commands a retract in the same cycle; a protective stop ends the maneuver
with no further commands; a lost connection stops the program through the dashboard server
(the control interface is never asked to reconnect).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from maneuvers.arm import (
    Arm,
    ArmState,
    Vector6,
    normal_force_n,
    offset_along_normal,
    refusal_reason,
    sensor_to_base,
)
from maneuvers.ceilings import check_executor, check_profile
from maneuvers.errors import ManeuverError, SafetyError
from maneuvers.force import ContactPhase, ForceConfig, ForceController
from maneuvers.paths import Profile
from maneuvers.safety import SafetyEnvelope, SafetyLimits, ViolationKind
from maneuvers.surfaces import SurfaceModel
from maneuvers.zeroing import ZEROED_BY, ForceZero
from recorder.runtime import RealtimeSettings
from schemas.rotations import rotvec_to_matrix
from schemas.vocabulary import Phase

_log = logging.getLogger(__name__)

_ZERO = np.zeros(6)


@dataclass(frozen=True, kw_only=True)
class ExecutorConfig:
    """How the executor drives the arm."""

    control_rate_hz: float = 125.0
    speed_accel_mps2: float = 5.0  # speedL acceleration bound (m/s², and rad/s² for rotation)
    stop_decel_mps2: float = 2.0
    move_speed_mps: float = 0.05  # moveL to the start pose and away
    move_accel_mps2: float = 0.5
    move_tolerance_m: float = 5e-4
    move_timeout_s: float = 30.0
    zero_force_sensor: bool = True  # zero the force reading at the start pose, out of contact
    zero_settle_s: float = 0.1  # rest this long before zeroing
    command_latency_cycles: int = 1  # a command shows in the state one controller cycle later
    # How late the force source reports a force (maneuvers.force_sources.reading_lag_s): a plan sets
    # it from its [rig.force_sensor], and an executor on a wrist sensor's arm never takes less.
    force_lag_s: float = 0.0
    position_gain_per_s: float = 5.0  # pulls the contact point back onto the planned path
    position_correction_mps: float = 0.01  # bound on that correction
    hold_height: bool = False  # baseline for benchmarks: no regulation during the profile
    pace_by_controller: bool = True  # start each cycle when the controller's next state arrives
    poll_s: float = 0.0002  # how often to look for it
    freeze_gc: bool = True  # no full collector passes while running (see recorder.runtime)
    force: ForceConfig = field(default_factory=ForceConfig)
    safety: SafetyLimits = field(default_factory=SafetyLimits)

    def __post_init__(self) -> None:
        for name in (
            "control_rate_hz",
            "speed_accel_mps2",
            "stop_decel_mps2",
            "move_speed_mps",
            "move_accel_mps2",
            "move_tolerance_m",
            "move_timeout_s",
            "zero_settle_s",
            "position_correction_mps",
            "poll_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ManeuverError(f"executor.{name} must be positive, got {value!r}.")
        if not (math.isfinite(self.force_lag_s) and self.force_lag_s >= 0):
            raise ManeuverError(f"executor.force_lag_s must be 0 or more, got {self.force_lag_s!r}.")
        if self.command_latency_cycles < 0:
            raise ManeuverError(
                f"executor.command_latency_cycles must be 0 or more, got {self.command_latency_cycles}."
            )
        for name in ("position_gain_per_s",):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ManeuverError(f"executor.{name} must be zero or positive, got {value!r}.")
        if self.move_speed_mps > self.safety.max_speed_mps:
            raise SafetyError(
                f"executor.move_speed_mps {self.move_speed_mps} m/s exceeds the speed limit "
                f"{self.safety.max_speed_mps} m/s."
            )
        if self.force.max_force_n != self.safety.max_force_n:
            object.__setattr__(
                self, "force", dataclasses.replace(self.force, max_force_n=self.safety.max_force_n)
            )

    @property
    def period_s(self) -> float:
        """The control period."""
        return 1.0 / self.control_rate_hz


class Outcome(Enum):
    """How a maneuver ended."""

    COMPLETED = "completed"
    FORCE_LIMIT = "force_limit"
    WORKSPACE = "workspace"
    PROTECTIVE_STOP = "protective_stop"
    CONNECTION_LOST = "connection_lost"
    NO_CONTACT = "no_contact"
    REFUSED = "refused"


_OUTCOME_OF = {
    ViolationKind.FORCE_LIMIT: Outcome.FORCE_LIMIT,
    ViolationKind.WORKSPACE: Outcome.WORKSPACE,
    ViolationKind.PROTECTIVE_STOP: Outcome.PROTECTIVE_STOP,
    ViolationKind.CONNECTION_LOST: Outcome.CONNECTION_LOST,
}


@dataclass(frozen=True, slots=True)
class CycleRecord:
    """What the executor did in one control cycle (one /maneuver/state message)."""

    stamp_ns: int
    phase: Phase
    stroke_index: int
    stroke_direction_rad: float
    commanded_twist: Vector6  # base frame, as sent
    target_force_n: float
    measured_force_n: float
    state: ArmState
    profile_time_s: float = math.nan  # where in the profile this cycle is (NaN outside it)


@dataclass(frozen=True)
class ExecutionResult:
    """The end of one maneuver."""

    outcome: Outcome
    message: str
    cycles: int  # cycle records emitted (with `run`'s on_ready: since it, the recorded ones)
    start_pose: Vector6
    contact_pose: Vector6 | None
    max_force_n: float
    scaled_commands: int
    late_cycles: int = 0  # speed-control cycles more than two periods after the previous one
    max_cycle_gap_s: float = 0.0  # the longest gap between speed-control cycles (a starved loop)

    @property
    def ok(self) -> bool:
        """The maneuver ran to its end."""
        return self.outcome is Outcome.COMPLETED


class _AbortError(Exception):
    def __init__(self, outcome: Outcome, message: str, state: ArmState | None) -> None:
        super().__init__(message)
        self.outcome = outcome
        self.message = message
        self.state = state


def covering_force_lag(config: ExecutorConfig, arm: Arm) -> ExecutorConfig:
    """`config` with at least the reading lag of the force that `arm` reports (a `SensorArm`'s
    wrist sensor), so the approach model covers the sensor the executor really regulates on,
    whatever the caller's configuration said."""
    lag = float(getattr(arm, "force_lag_s", 0.0))
    return config if lag <= config.force_lag_s else dataclasses.replace(config, force_lag_s=lag)


class ManeuverExecutor:
    """Drives one maneuver at a time on `arm`; `on_cycle` receives every cycle's record."""

    def __init__(
        self,
        arm: Arm,
        config: ExecutorConfig,
        *,
        on_cycle: Callable[[CycleRecord], None] | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.arm = arm
        self.config = covering_force_lag(config, arm)
        self.on_cycle = on_cycle
        self._clock_ns = clock_ns
        self._sleep = sleep
        self._envelope = SafetyEnvelope(self.config.safety, self.config.period_s)
        self._deadline_ns = 0
        self._cycles = 0
        self._max_force_n = 0.0
        self._target_n = math.nan
        self._surface: SurfaceModel | None = None
        self._origin: NDArray[np.float64] | None = None
        self._last_read_ns = 0
        self._max_gap_ns = 0
        self._late_cycles = 0
        self._fresh: ArmState | None = None
        self._last_controller_s: float | None = None

    # ---- the cycle -------------------------------------------------------------------------

    def _wait(self) -> None:
        """Until the next cycle: a fixed period after the last one, then (paced by the controller)
        until its next state arrives, so every cycle acts on fresh data at the same phase of the
        controller's cycle, and the command latency is the same in every run."""
        cfg = self.config
        period_ns = round(cfg.period_s * 1e9)
        self._deadline_ns += period_ns
        now = self._clock_ns()
        if self._deadline_ns < now - period_ns:  # far behind (a stall): re-anchor, never burst
            self._deadline_ns = now
        lead_ns = period_ns // 4 if cfg.pace_by_controller else 0
        delay = (self._deadline_ns - lead_ns - now) * 1e-9
        if delay > 0:
            self._sleep(delay)
        if not cfg.pace_by_controller:
            return
        previous = self._last_controller_s
        try:
            state = self.arm.read_new(previous, self._deadline_ns + period_ns, cfg.poll_s)
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"Reading the arm failed: {exc}.", None) from exc
        self._fresh = state
        if state.controller_time_s != previous:
            self._deadline_ns = state.stamp_ns  # lock onto the controller's phase

    def _read_arm(self) -> ArmState:
        try:
            return self.arm.read()
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"Reading the arm failed: {exc}.", None) from exc

    def _read(self) -> ArmState:
        """This cycle's state: the one `_wait` saw arrive, else a new read."""
        state, self._fresh = self._fresh, None
        if state is None:
            state = self._read_arm()
        self._last_controller_s = state.controller_time_s
        self._max_force_n = max(self._max_force_n, normal_force_n(state.tcp_pose, state.tcp_force))
        return state

    def _timed(self, state: ArmState) -> None:
        """Count late cycles while in contact under speed control (moves block by design)."""
        if self._last_read_ns:
            gap_ns = state.stamp_ns - self._last_read_ns
            self._max_gap_ns = max(self._max_gap_ns, gap_ns)
            self._late_cycles += gap_ns > 2 * self.config.period_s * 1e9
        self._last_read_ns = state.stamp_ns

    def _check(self, state: ArmState, *, force: bool = True) -> None:
        violation = self._envelope.check_state(state)
        if violation is None or (not force and violation.kind is ViolationKind.FORCE_LIMIT):
            return
        raise _AbortError(_OUTCOME_OF[violation.kind], violation.message, state)

    def _emit(
        self,
        state: ArmState,
        phase: Phase,
        twist: NDArray[np.float64],
        *,
        stroke: int = -1,
        direction: float = math.nan,
        profile_time_s: float = math.nan,
    ) -> None:
        self._cycles += 1
        if self.on_cycle is not None:
            t = twist.tolist()
            self.on_cycle(
                CycleRecord(
                    stamp_ns=state.stamp_ns,
                    phase=phase,
                    stroke_index=stroke,
                    stroke_direction_rad=direction,
                    commanded_twist=(t[0], t[1], t[2], t[3], t[4], t[5]),
                    target_force_n=self._target_n,
                    measured_force_n=self._measure(state),
                    state=state,
                    profile_time_s=profile_time_s,
                )
            )

    def _send(self, state: ArmState, sensor_twist: NDArray[np.float64]) -> NDArray[np.float64]:
        base = sensor_to_base(sensor_twist, state.tcp_pose)
        base, violation = self._envelope.limit_twist(base, state.tcp_pose)
        if violation is not None:
            raise _AbortError(_OUTCOME_OF[violation.kind], violation.message, state)
        try:
            accepted = self.arm.speed(base.tolist(), self.config.speed_accel_mps2)
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"speedL failed: {exc}.", state) from exc
        if not accepted:
            self._refused(state, "speedL")
        return base

    def _stop(self, state: ArmState, *, move: bool = False) -> None:
        """speedStop (stopL for a move); a failure means the control link is gone."""
        try:
            if move:
                self.arm.stop_move(self.config.stop_decel_mps2)
            else:
                self.arm.stop(self.config.stop_decel_mps2)
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"Stopping the arm failed: {exc}.", state) from exc

    def _refused(self, state: ArmState, command: str) -> None:
        after = self._read()
        self._check(after)  # a protective stop, stale state or a lost link names itself
        why = refusal_reason(after)
        raise _AbortError(Outcome.REFUSED, f"The controller refused {command}: {why}.", after)

    # ---- phases ----------------------------------------------------------------------------

    def _move(self, pose: Sequence[float], phase: Phase, *, check_force: bool = True) -> ArmState:
        cfg = self.config
        self._envelope.check_pose(pose, f"{phase.name.lower()} target")
        state = self._read()
        self._check(state, force=check_force)
        if (
            np.linalg.norm(np.subtract(state.tcp_pose[:3], pose[:3])) < cfg.move_tolerance_m
            and np.linalg.norm(np.subtract(state.tcp_pose[3:], pose[3:])) < 1e-3
        ):
            return state
        try:
            accepted = self.arm.move(pose, cfg.move_speed_mps, cfg.move_accel_mps2)
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"moveL failed: {exc}.", state) from exc
        if not accepted:
            self._refused(state, "moveL")
        start_ns = self._clock_ns()
        while True:
            state = self._read()
            self._check(state, force=check_force)
            self._emit(state, phase, _ZERO)
            if self._arrived(state, pose):
                return state
            if (self._clock_ns() - start_ns) * 1e-9 > cfg.move_timeout_s:
                self._stop(state, move=True)
                raise _AbortError(
                    Outcome.REFUSED,
                    f"The arm did not reach the {phase.name.lower()} target within {cfg.move_timeout_s} s.",
                    state,
                )
            self._wait()

    def _arrived(self, state: ArmState, pose: Sequence[float]) -> bool:
        dist = float(np.linalg.norm(np.subtract(state.tcp_pose[:3], pose[:3])))
        rot = rotvec_to_matrix(state.tcp_pose[3:]).T @ rotvec_to_matrix(pose[3:])
        angle = math.acos(max(-1.0, min(1.0, (float(np.trace(rot)) - 1.0) / 2.0)))
        still = float(np.linalg.norm(state.tcp_speed[:3])) < 1e-3
        return dist < self.config.move_tolerance_m and angle < 2e-3 and still

    def _zero(self) -> ForceZero:
        """Rest briefly at the start pose, then take the force reading there as zero; what it
        removed (the mean reading at rest) and by when it had taken effect."""
        rest: list[ArmState] = []
        for _ in range(max(1, round(self.config.zero_settle_s / self.config.period_s))):
            state = self._read()
            self._check(state)
            self._emit(state, Phase.APPROACH, _ZERO)
            rest.append(state)
            self._wait()
        try:
            accepted = self.arm.zero_force_sensor()
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"zeroFtSensor failed: {exc}.", None) from exc
        if not accepted:
            self._refused(self._read(), "zeroFtSensor")
        # Act only on states produced after the zeroing took effect.
        self._fresh = None
        self._last_controller_s = self._read_arm().controller_time_s
        self._wait()
        effective_ns = self._fresh.stamp_ns if self._fresh is not None else self._clock_ns()
        tare = getattr(self.arm, "tare", None)  # a wrist sensor's (maneuvers.sensor_arm.SensorArm)
        by = getattr(self.arm, "zeroed_by", ZEROED_BY)
        return ForceZero.of(rest, effective_ns, by=by, tare=tare)

    def _ready(self, on_ready: Callable[[ForceZero | None], None], zero: ForceZero | None) -> None:
        """At rest at the start pose, zeroed: the caller starts recording. That may outlast the
        arm link's watchdog grace, so the arm is prepared again (the program restarted if the
        watchdog stopped it) and the cycles pick up from a fresh state."""
        on_ready(zero)
        self._cycles = 0  # from here on: the cycles the recording holds
        self._prepare()
        self._fresh = None
        self._last_controller_s = self._read_arm().controller_time_s
        self._deadline_ns = self._clock_ns()
        self._wait()

    def _approach(self, controller: ForceController) -> ArmState:
        dt = self.config.period_s
        while True:
            state = self._read()
            self._check(state)
            self._timed(state)
            force = normal_force_n(state.tcp_pose, state.tcp_force)
            vz = controller.step(force, dt)
            if controller.approach_exhausted:
                travel_mm = self.config.force.approach_max_travel_m * 1e3
                raise _AbortError(
                    Outcome.NO_CONTACT,
                    f"No contact within {travel_mm:.0f} mm of the start pose; lower the start "
                    "pose or check the surface.",
                    state,
                )
            phase = Phase.APPROACH if controller.phase is ContactPhase.APPROACH else Phase.SETTLE
            sent = self._send(state, np.array([0.0, 0.0, vz, 0.0, 0.0, 0.0]))
            self._emit(state, phase, sent)
            if controller.phase is ContactPhase.SETTLE and (
                controller.settled or controller.settle_timed_out
            ):
                if not controller.settled:
                    _log.warning(
                        "force did not settle within %.1f s; going on",
                        self.config.force.settle_timeout_s,
                    )
                controller.begin_regulation()
                self._wait()
                return state
            self._wait()

    def _measure(self, state: ArmState) -> float:
        """The regulated normal force: along the modelled contact normal on a curved surface
        during the maneuver (friction has no part in it), else along the fingertip's axis."""
        if self._surface is None or self._origin is None:
            return normal_force_n(state.tcp_pose, state.tcp_force)
        normal = self._surface.normal(np.asarray(state.tcp_pose[:3]) - self._origin)
        return float(normal @ np.asarray(state.tcp_force[:3]))

    def _profile(self, profile: Profile, controller: ForceController, contact: ArmState) -> None:
        cfg = self.config
        dt = cfg.period_s
        origin = np.asarray(contact.tcp_pose[:3])
        rot0 = rotvec_to_matrix(contact.tcp_pose[3:])
        self._origin = origin
        steps = math.ceil(profile.duration_s / dt) + 1
        twists = profile.sample(np.arange(steps) * dt)
        # Where the contact point should be at each step, the commands being `lag` steps late.
        lag = cfg.command_latency_cycles
        planned = np.vstack([np.zeros((lag, 2)), np.cumsum(twists[:, :2], axis=0) * dt])
        for k in range(steps):
            state = self._read()
            self._check(state)
            self._timed(state)
            twist = twists[k].copy()
            if not cfg.hold_height:
                twist[2] = controller.step(self._measure(state), dt)
                if controller.approach_exhausted:
                    travel_mm = cfg.force.approach_max_travel_m * 1e3
                    raise _AbortError(
                        Outcome.NO_CONTACT,
                        f"Contact was lost during the maneuver and not found again within "
                        f"{travel_mm:.0f} mm.",
                        state,
                    )
            moved = np.asarray(state.tcp_pose[:3]) - origin
            twist[:2] += self._path_correction(planned[k], (rot0.T @ moved)[:2])
            if self._surface is not None and not cfg.hold_height:
                rot = rotvec_to_matrix(state.tcp_pose[3:])
                velocity = rot @ twists[k][:3]
                # Evaluate where the TCP will be when the command takes effect.
                ahead = moved + lag * dt * velocity
                dz_dt = self._surface.height_rate(ahead, velocity)
                twist[2] += float(rot[2, 2]) * dz_dt  # base z rate → speed along the normal
            seg = profile.segment_at(min(k * dt, profile.duration_s))
            assert seg is not None
            sent = self._send(state, twist)
            self._emit(
                state,
                seg.phase,
                sent,
                stroke=seg.stroke_index,
                direction=seg.direction_rad,
                profile_time_s=k * dt,
            )
            self._wait()
        self._origin = None

    def _path_correction(
        self, planned: NDArray[np.float64], actual: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """A bounded tangential velocity toward the planned contact point (sensor frame): timing
        hiccups would otherwise add up into a drift of the stroke ends."""
        cfg = self.config
        correction = cfg.position_gain_per_s * (planned - actual)
        norm = float(np.linalg.norm(correction))
        if norm > cfg.position_correction_mps:
            correction *= cfg.position_correction_mps / norm
        return correction

    def _retract(self, start: Sequence[float]) -> None:
        cfg = self.config
        state = self._read()
        self._check(state, force=False)
        self._stop(state)
        self._emit(state, Phase.RETRACT, _ZERO)
        self._wait()
        lifted = offset_along_normal(state.tcp_pose, -cfg.force.retract_distance_m)
        self._move(lifted, Phase.RETRACT, check_force=False)
        self._move(start, Phase.RETRACT)

    def _escape(self, breach: ArmState) -> str:
        """Force limit: retract along the normal, starting in the cycle that saw the breach."""
        cfg = self.config
        up = np.array([0.0, 0.0, -cfg.force.retract_speed_mps, 0.0, 0.0, 0.0])
        sent = self._send(breach, up)
        self._emit(breach, Phase.ABORT, sent)
        normal = rotvec_to_matrix(breach.tcp_pose[3:])[:, 2]
        origin = np.asarray(breach.tcp_pose[:3])
        limit_s = 3.0 * cfg.force.retract_distance_m / cfg.force.retract_speed_mps + 1.0
        start_ns = self._clock_ns()
        while True:
            self._wait()
            state = self._read()
            self._check(state, force=False)
            lifted = -float(normal @ (np.asarray(state.tcp_pose[:3]) - origin))
            force = normal_force_n(state.tcp_pose, state.tcp_force)
            done = lifted >= cfg.force.retract_distance_m and force < cfg.force.contact_threshold_n
            if done or (self._clock_ns() - start_ns) * 1e-9 > limit_s:
                self._stop(state)
                self._emit(state, Phase.RETRACT, _ZERO)
                return f"retracted {lifted * 1e3:.1f} mm"
            sent = self._send(state, up)
            self._emit(state, Phase.RETRACT, sent)

    # ---- the maneuver ----------------------------------------------------------------------

    def precheck(self, profile: Profile, start_pose: Sequence[float]) -> None:
        """Raise `SafetyError` if the maneuver from `start_pose` could leave the envelope."""
        check_maneuver(self.config, profile, start_pose)

    def run(
        self,
        profile: Profile,
        target_force_n: float,
        *,
        start_pose: Sequence[float] | None = None,
        surface: SurfaceModel | None = None,
        on_ready: Callable[[ForceZero | None], None] | None = None,
    ) -> ExecutionResult:
        """Run `profile` holding `target_force_n` (on `surface`, when curved: height feedforward
        and contact-normal force). Raises only for a plan outside the envelope (or what `on_ready`
        raises, the arm halted first); whatever the arm does ends in the returned result.

        `on_ready` is called once the arm rests at the start pose with the force zeroed (its
        `ForceZero`; None when `zero_force_sensor` is off), before the approach: a recording
        started there holds no sample from before the zeroing. It is not called when the
        maneuver ends before that."""
        controller = ForceController(self.config.force, target_force_n)
        self._surface, self._origin = surface, None
        self._last_read_ns = self._max_gap_ns = self._late_cycles = 0
        self._fresh, self._last_controller_s = None, None
        self._cycles, self._max_force_n, self._target_n = 0, 0.0, target_force_n
        self._deadline_ns = self._clock_ns()
        try:
            first = self._read()
        except _AbortError as abort:
            nowhere: Vector6 = (math.nan,) * 6
            return self._result(abort.outcome, abort.message, nowhere, None)
        start: Vector6 = tuple(start_pose) if start_pose is not None else first.tcp_pose  # type: ignore[assignment]
        self.precheck(profile, start)
        contact: ArmState | None = None
        realtime = RealtimeSettings(switch_interval_s=None, freeze_gc=self.config.freeze_gc)
        realtime.apply()
        try:
            try:
                self._prepare()
                self._check(first)
                self._move(start, Phase.APPROACH)
                zero = self._zero() if self.config.zero_force_sensor else None
                if on_ready is not None:
                    self._ready(on_ready, zero)
                contact = self._approach(controller)
                self._profile(profile, controller, contact)
                self._retract(start)
            except _AbortError as abort:
                return self._aborted(abort, start, contact)
        except BaseException:
            # Ctrl-C, SIGTERM or SIGHUP (the CLI raises them here), or the cycle callback failed,
            # also inside `_aborted`'s own stopping: never leave the arm moving, then lift it off.
            self._halt()
            self._lift_off()
            raise
        finally:
            realtime.restore()
        state = self._read()
        self._emit(state, Phase.IDLE, _ZERO)
        return self._result(Outcome.COMPLETED, "The maneuver completed.", start, contact)

    def _prepare(self) -> None:
        """The control program running and the controller's watchdog armed, before any motion."""
        try:
            self.arm.prepare()
        except (RuntimeError, ConnectionError) as exc:
            raise _AbortError(Outcome.CONNECTION_LOST, f"Preparing the arm failed: {exc}", None) from exc

    def _lift_off(self) -> None:
        """After an interrupt: lift the fingertip `retract_distance_m` off the surface (best
        effort; a lost link ends it, and a second interrupt cuts it short after a halt)."""
        try:
            state = self._read_arm()
            lifted = offset_along_normal(state.tcp_pose, -self.config.force.retract_distance_m)
            self._envelope.check_pose(lifted, "retract target")
            self._move(lifted, Phase.RETRACT, check_force=False)
        except (_AbortError, SafetyError) as exc:
            _log.warning("no retract after the interrupt: %s", exc)
        except BaseException:
            self._halt()
            raise

    def _halt(self) -> None:
        """Stop the arm whatever state the link is in: speedStop, else the independent path."""
        try:
            if self.arm.stop(self.config.stop_decel_mps2):
                return
        except Exception as exc:  # the control link may be gone: try the other way
            _log.error("speedStop failed: %s", exc)
        self.arm.halt()

    def _aborted(self, abort: _AbortError, start: Vector6, contact: ArmState | None) -> ExecutionResult:
        message = abort.message
        if abort.outcome is Outcome.FORCE_LIMIT and abort.state is not None:
            try:
                message += f" Stopped and {self._escape(abort.state)}."
            except _AbortError as second:
                message += f" The retract ended early: {second.message}"
                return self._result(second.outcome, message, start, contact)
            _log.warning("maneuver ended early: %s", message)
            return self._result(abort.outcome, message, start, contact)
        if abort.outcome in (Outcome.WORKSPACE, Outcome.NO_CONTACT, Outcome.REFUSED):
            try:
                self.arm.stop(self.config.stop_decel_mps2)
                if abort.outcome is Outcome.NO_CONTACT:
                    self._move(start, Phase.RETRACT)
            except (_AbortError, RuntimeError, ConnectionError) as second:
                message += f" Stopping failed: {second}"
        elif abort.outcome is Outcome.PROTECTIVE_STOP:
            message += " Clear the stop on the teach pendant before going on."
        elif abort.outcome is Outcome.CONNECTION_LOST:
            # The controller keeps the last speedL when the link drops: stop it another way.
            halted = self.arm.halt()
            message += (
                " The program was stopped through the dashboard server."
                if halted
                else " Stopping the program through the dashboard server failed: stop the arm now."
            )
        if abort.state is not None:
            self._emit(abort.state, Phase.ABORT, _ZERO)
        _log.warning("maneuver ended early: %s", message)
        return self._result(abort.outcome, message, start, contact)

    def _result(
        self, outcome: Outcome, message: str, start: Vector6, contact: ArmState | None
    ) -> ExecutionResult:
        return ExecutionResult(
            outcome=outcome,
            message=message,
            cycles=self._cycles,
            start_pose=start,
            contact_pose=contact.tcp_pose if contact is not None else None,
            max_force_n=self._max_force_n,
            scaled_commands=self._envelope.scaled_commands,
            late_cycles=self._late_cycles,
            max_cycle_gap_s=self._max_gap_ns * 1e-9,
        )


def check_maneuver(config: ExecutorConfig, profile: Profile, start_pose: Sequence[float] | None) -> None:
    """Raise `SafetyError` (`ManeuverError`) if `profile` could leave the envelope (or the arm
    could not follow it): the settings' and the profile's ceilings (the approach speed among
    them: docs/safety.md), speeds, accelerations and, given `start_pose`, the start pose and the
    stroke reach at the start height and at the deepest approach."""
    check_executor(config)
    check_profile(profile)
    lim = config.safety
    envelope = SafetyEnvelope(lim, config.period_s)
    if profile.peak_linear_speed_mps > lim.max_speed_mps:
        raise SafetyError(
            f"The profile's speed {profile.peak_linear_speed_mps:g} m/s exceeds the limit "
            f"{lim.max_speed_mps} m/s."
        )
    if profile.peak_angular_speed_radps > lim.max_angular_speed_radps:
        raise SafetyError(
            f"The profile's angular speed {profile.peak_angular_speed_radps:g} rad/s exceeds the "
            f"limit {lim.max_angular_speed_radps} rad/s."
        )
    accel = max(profile.peak_linear_accel_mps2, profile.peak_angular_accel_radps2)
    if accel > config.speed_accel_mps2:
        raise ManeuverError(
            f"The profile accelerates at {accel:g} m/s² (or rad/s²), above the arm's speedL "
            f"acceleration {config.speed_accel_mps2:g}: it would lag the plan; lower the profile's "
            "acceleration or raise rig.speed_accel_mps2."
        )
    if start_pose is None:
        return
    envelope.check_pose(start_pose, "start pose")
    rot = rotvec_to_matrix(start_pose[3:])
    excursion = profile.max_excursion_m
    origin = np.asarray(start_pose[:3], dtype=np.float64)
    for depth in (0.0, config.force.approach_max_travel_m):
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            corner = origin + rot @ np.array([dx * excursion, dy * excursion, depth])
            envelope.check_pose(corner.tolist(), "maneuver's reach")
