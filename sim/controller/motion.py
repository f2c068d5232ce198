"""TCP-level motion model of the emulated UR10 (no joint kinematics).

Modes: speedL (twist with an acceleration ramp, optional duration), stop (ramp to rest), moveL
(trapezoidal profile along the straight line, rotation interpolated on the geodesic), servoL
(first-order tracking with the lookahead time as time constant). Force mode is an admittance
overlaid on any mode: along each selected axis of the task frame the velocity is
``(commanded_wrench + environment_wrench) / damping`` clamped to the axis limit, so the force the
robot applies (= minus the reported environment force) settles at the commanded wrench.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.world_rotations import (
    Mat,
    Vec,
    integrate_rotation,
    matrix_to_pose,
    pose_to_matrix,
    rotation_error,
    rotvec_to_matrix,
)

_STEADY_SPEED_M_S = 1e-4
_STEADY_ROT_RAD_S = 1e-3


@dataclass(frozen=True, kw_only=True)
class MotionConfig:
    """Limits and gains of the motion model."""

    max_speed_m_s: float = 3.0
    max_rot_speed_rad_s: float = 3.14
    default_accel_m_s2: float = 1.2
    protective_decel_m_s2: float = 10.0
    force_damping_n_s_m: float = 100.0
    torque_damping_nm_s_rad: float = 2.0

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_rot_speed_rad_s", "default_accel_m_s2"):
            if getattr(self, name) <= 0:
                raise ValueError(f"MotionConfig.{name} must be positive.")
        if self.force_damping_n_s_m <= 0 or self.torque_damping_nm_s_rad <= 0:
            raise ValueError("MotionConfig force-mode damping must be positive.")


@dataclass
class Trapezoid:
    """A rest-to-rest trapezoidal profile over a distance (m or rad)."""

    distance: float
    speed: float
    accel: float
    t_acc: float = 0.0
    duration_s: float = 0.0

    def __post_init__(self) -> None:
        if self.distance <= 0:
            return
        if self.distance < self.speed**2 / self.accel:
            self.t_acc = math.sqrt(self.distance / self.accel)
            self.speed = self.accel * self.t_acc
            self.duration_s = 2 * self.t_acc
        else:
            self.t_acc = self.speed / self.accel
            self.duration_s = 2 * self.t_acc + (self.distance - self.speed * self.t_acc) / self.speed

    def at(self, t: float) -> tuple[float, float]:
        """(fraction of the distance covered, its rate per second) at time t."""
        if self.distance <= 0 or t >= self.duration_s:
            return 1.0, 0.0
        a, ta, v, total = self.accel, self.t_acc, self.speed, self.duration_s
        if t < ta:
            s, ds = 0.5 * a * t * t, a * t
        elif t < total - ta:
            s, ds = 0.5 * a * ta * ta + v * (t - ta), v
        else:
            rest = total - t
            s, ds = self.distance - 0.5 * a * rest * rest, a * rest
        return s / self.distance, ds / self.distance


@dataclass
class LinearMove:
    start_position: Vec
    start_rot: Mat
    delta_position: Vec
    delta_rotvec: Vec
    profile: Trapezoid
    elapsed_s: float = 0.0

    @property
    def fraction(self) -> float:
        return self.profile.at(self.elapsed_s)[0]

    @property
    def done(self) -> bool:
        return self.elapsed_s >= self.profile.duration_s


@dataclass
class ForceMode:
    rot: Mat
    selection: tuple[bool, ...]
    wrench: Vec
    limits: Vec


def _ramp(current: Vec, target: Vec, max_step: float) -> Vec:
    delta = target - current
    norm = float(np.linalg.norm(delta))
    if norm <= max_step:
        return target.copy()
    result: Vec = current + delta * (max_step / norm)
    return result


def _clamp_norm(v: Vec, limit: float) -> Vec:
    norm = float(np.linalg.norm(v))
    return v * (limit / norm) if norm > limit else v


@dataclass
class MotionModel:
    """The TCP's pose and twist, advanced one controller cycle at a time."""

    config: MotionConfig
    position: Vec
    rot: Mat
    v: Vec = field(default_factory=lambda: np.zeros(3))
    w: Vec = field(default_factory=lambda: np.zeros(3))
    mode: str = "idle"
    _cmd_v: Vec = field(default_factory=lambda: np.zeros(3))
    _cmd_w: Vec = field(default_factory=lambda: np.zeros(3))
    _target_v: Vec = field(default_factory=lambda: np.zeros(3))
    _target_w: Vec = field(default_factory=lambda: np.zeros(3))
    _accel: float = 1.2
    _speed_left_s: float | None = None
    _move: LinearMove | None = None
    _servo_target: tuple[Vec, Mat] | None = None
    _servo_tau_s: float = 0.1
    force: ForceMode | None = None

    @classmethod
    def at_pose(cls, config: MotionConfig, pose: Vec) -> MotionModel:
        position, rot = pose_to_matrix(pose)
        return cls(config=config, position=position, rot=rot)

    # -- commands ------------------------------------------------------------------------

    def speed_l(self, xd: Vec, accel: float, duration_s: float) -> None:
        if self.mode != "speed":
            self._cmd_v, self._cmd_w = self.v.copy(), self.w.copy()
        self.mode = "speed"
        self._move = self._servo_target = None
        self._target_v = _clamp_norm(np.asarray(xd[:3], float), self.config.max_speed_m_s)
        self._target_w = _clamp_norm(np.asarray(xd[3:6], float), self.config.max_rot_speed_rad_s)
        self._accel = accel if accel > 0 else self.config.default_accel_m_s2
        self._speed_left_s = duration_s if duration_s > 0 else None

    def stop(self, decel: float) -> None:
        """Ramp the commanded motion to rest (speedStop, stopL, servoStop, end of moves)."""
        if self.mode in ("move", "servo"):
            self._cmd_v, self._cmd_w = self.v.copy(), self.w.copy()
        self.mode = "stop"
        self._move = self._servo_target = None
        self._target_v, self._target_w = np.zeros(3), np.zeros(3)
        self._accel = decel if decel > 0 else self.config.default_accel_m_s2

    def halt(self) -> None:
        """Protective stop: leave force mode and brake hard."""
        self.force = None
        self.stop(self.config.protective_decel_m_s2)

    def move_l(self, pose: Vec, speed: float, accel: float) -> None:
        target_position, target_rot = pose_to_matrix(pose)
        delta_position = target_position - self.position
        delta_rotvec = rotation_error(self.rot, target_rot)
        speed = min(speed if speed > 0 else 0.25, self.config.max_speed_m_s)
        accel = accel if accel > 0 else self.config.default_accel_m_s2
        linear = Trapezoid(float(np.linalg.norm(delta_position)), speed, accel)
        angular = Trapezoid(float(np.linalg.norm(delta_rotvec)), speed * 4, accel * 4)
        profile = linear if linear.duration_s >= angular.duration_s else angular
        self._move = LinearMove(self.position.copy(), self.rot.copy(), delta_position,
                                delta_rotvec, profile)  # fmt: skip
        self.mode = "move"
        self._servo_target = None

    @property
    def move_fraction(self) -> float:
        """Progress of the current moveL in [0, 1] (1 when none is running)."""
        return 1.0 if self._move is None else self._move.fraction

    @property
    def moving_linear(self) -> bool:
        return self._move is not None and not self._move.done

    def servo_l(self, pose: Vec, lookahead_s: float) -> None:
        self._servo_target = pose_to_matrix(pose)
        self._servo_tau_s = min(max(lookahead_s, 0.03), 0.2)
        self.mode = "servo"
        self._move = None

    def force_mode(self, frame: Vec, selection: tuple[bool, ...], wrench: Vec, limits: Vec) -> None:
        self.force = ForceMode(rotvec_to_matrix(np.asarray(frame[3:6], float)), selection,
                               np.asarray(wrench, float), np.abs(np.asarray(limits, float)))  # fmt: skip

    def force_mode_stop(self) -> None:
        self.force = None

    @property
    def steady(self) -> bool:
        speed, rot_speed = float(np.linalg.norm(self.v)), float(np.linalg.norm(self.w))
        return speed < _STEADY_SPEED_M_S and rot_speed < _STEADY_ROT_RAD_S

    @property
    def pose(self) -> Vec:
        return matrix_to_pose(self.position, self.rot)

    @property
    def twist(self) -> Vec:
        return np.concatenate([self.v, self.w])

    # -- stepping ------------------------------------------------------------------------

    def step(self, dt_s: float, env_wrench: Vec) -> None:
        """Advance one cycle; env_wrench is the (zeroed) force/torque reading in the base frame."""
        if self.mode == "move" and self._move is not None and self.force is None:
            self._step_move_exact(dt_s)
            return
        v, w = self._commanded(dt_s)
        if self.force is not None:
            v, w = self._admittance(v, w, env_wrench)
        self.v, self.w = v, w
        self.position = self.position + v * dt_s
        self.rot = integrate_rotation(self.rot, w, dt_s)

    def _commanded(self, dt_s: float) -> tuple[Vec, Vec]:
        if self.mode in ("speed", "stop"):
            return self._step_ramp(dt_s)
        if self.mode == "servo" and self._servo_target is not None:
            target_position, target_rot = self._servo_target
            v = _clamp_norm((target_position - self.position) / self._servo_tau_s,
                            self.config.max_speed_m_s)  # fmt: skip
            w = _clamp_norm(rotation_error(self.rot, target_rot) / self._servo_tau_s,
                            self.config.max_rot_speed_rad_s)  # fmt: skip
            return v, w
        if self.mode == "move" and self._move is not None:
            move = self._move
            move.elapsed_s += dt_s
            _, rate = move.profile.at(move.elapsed_s)
            if move.done:
                self._finish_move()
            return move.delta_position * rate, move.delta_rotvec * rate
        return np.zeros(3), np.zeros(3)

    def _step_ramp(self, dt_s: float) -> tuple[Vec, Vec]:
        if self._speed_left_s is not None:
            self._speed_left_s -= dt_s
            if self._speed_left_s <= 0:
                self._speed_left_s = None
                self._target_v, self._target_w = np.zeros(3), np.zeros(3)
        step = self._accel * dt_s
        self._cmd_v = _ramp(self._cmd_v, self._target_v, step)
        self._cmd_w = _ramp(self._cmd_w, self._target_w, step)
        at_rest = not self._cmd_v.any() and not self._cmd_w.any()
        if self.mode == "stop" and at_rest:
            self.mode = "idle"
        return self._cmd_v.copy(), self._cmd_w.copy()

    def _step_move_exact(self, dt_s: float) -> None:
        move = self._move
        assert move is not None
        move.elapsed_s += dt_s
        fraction, rate = move.profile.at(move.elapsed_s)
        self.position = move.start_position + move.delta_position * fraction
        self.rot = rotvec_to_matrix(move.delta_rotvec * fraction) @ move.start_rot
        self.v, self.w = move.delta_position * rate, move.delta_rotvec * rate
        if move.done:
            self._finish_move()

    def _finish_move(self) -> None:
        self.mode = "idle"
        self._cmd_v, self._cmd_w = np.zeros(3), np.zeros(3)

    def _admittance(self, v: Vec, w: Vec, env_wrench: Vec) -> tuple[Vec, Vec]:
        force = self.force
        assert force is not None
        rot_t = force.rot.T
        v_task, w_task = rot_t @ v, rot_t @ w
        f_task, m_task = rot_t @ env_wrench[:3], rot_t @ env_wrench[3:6]
        cfg = self.config
        for axis in range(3):
            if force.selection[axis]:
                rate = (force.wrench[axis] + f_task[axis]) / cfg.force_damping_n_s_m
                limit = force.limits[axis]
                v_task[axis] = min(max(rate, -limit), limit)
            if force.selection[axis + 3]:
                rate = (force.wrench[axis + 3] + m_task[axis]) / cfg.torque_damping_nm_s_rad
                limit = force.limits[axis + 3]
                w_task[axis] = min(max(rate, -limit), limit)
        result_v: Vec = force.rot @ v_task
        result_w: Vec = force.rot @ w_task
        return result_v, result_w
