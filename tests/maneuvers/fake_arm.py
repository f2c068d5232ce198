"""A pure fake arm for executor unit tests: kinematics + a spring surface, on a virtual clock.

It implements the `maneuvers.arm.Arm` protocol only; the rig-level tests use the real ur-rtde
client against the emulated controller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from maneuvers.arm import ArmState, Vector6
from schemas.rotations import integrate_rotation, matrix_to_rotvec, rotvec_to_matrix


class VirtualClock:
    """Monotonic ns that only advances when someone sleeps; the arm steps every 8 ms of it."""

    def __init__(self, arm: FakeArm) -> None:
        self.ns = 1_000_000_000
        self.arm = arm
        self._next_step_ns = self.ns + 8_000_000

    def now(self) -> int:
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.ns += max(1, round(seconds * 1e9))
        while self.ns >= self._next_step_ns:
            self.arm.step()
            self._next_step_ns += 8_000_000


class FakeArm:
    """A TCP that follows speed/move commands; a surface z = `surface_z_m` with stiffness k."""

    def __init__(
        self,
        *,
        surface_z_m: float = 0.200,
        stiffness_npm: float = 5000.0,
        pose: Sequence[float] = (0.4, -0.3, 0.205, math.pi, 0.0, 0.0),
    ) -> None:
        self.dt_s = 0.008
        self.surface_z_m = surface_z_m
        self.k = stiffness_npm
        self.position = np.array(pose[:3], dtype=np.float64)
        self.rot = rotvec_to_matrix(pose[3:])
        self.velocity = np.zeros(6)
        self.command = np.zeros(6)
        self.target: np.ndarray | None = None
        self.safety_bits = 1
        self.connected = True
        self.refuse = False
        self.program_running = True  # False: ur-rtde refuses every command (runtime_state != 2)
        self.offset_n = 0.8  # the F/T sensor's offset, removed by zeroing
        self.zero_ref_n = 0.0
        self.frozen = False  # the controller's timestamp stops advancing
        self.timestamp_s = 0.0
        self.commands: list[tuple[str, tuple[float, ...]]] = []
        self.clock = VirtualClock(self)

    # physics
    def step(self) -> None:
        if not self.frozen:
            self.timestamp_s += self.dt_s
        if self.safety_bits & 0b100:
            self.velocity[:] = 0.0
            return
        if self.target is not None:
            delta = self.target - self.position
            dist = float(np.linalg.norm(delta))
            step = 0.05 * self.dt_s
            if dist <= step:
                self.position = self.target.copy()
                self.target = None
                self.velocity[:] = 0.0
            else:
                self.velocity[:3] = delta / dist * 0.05
                self.position += delta / dist * step
            return
        self.velocity = self.command.copy()  # one-cycle lag: the command acts next step
        self.position += self.velocity[:3] * self.dt_s
        w = self.velocity[3:]
        if np.linalg.norm(w) > 0:
            self.rot = integrate_rotation(self.rot, w, self.dt_s)

    @property
    def force_n(self) -> float:
        return self.k * max(self.surface_z_m - float(self.position[2]), 0.0)

    # the Arm protocol
    def read(self) -> ArmState:
        p = (*self.position.tolist(), *matrix_to_rotvec(self.rot).tolist())
        f = (0.0, 0.0, self.force_n + self.offset_n - self.zero_ref_n, 0.0, 0.0, 0.0)
        v = self.velocity.tolist()
        return ArmState(
            stamp_ns=self.clock.ns,
            controller_time_s=self.timestamp_s,
            tcp_pose=_v6(p),
            tcp_speed=_v6(v),
            tcp_force=_v6(f),
            safety_status_bits=self.safety_bits,
            connected=self.connected,
            program_running=self.program_running,
        )

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        while True:
            state = self.read()
            if state.controller_time_s != previous_controller_s or self.clock.now() >= until_ns:
                return state
            self.clock.sleep(poll_s)

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        self.commands.append(("speed", tuple(twist)))
        if self.refuse or self.safety_bits & 0b100 or not self.connected or not self.program_running:
            return False
        self.target = None
        self.command = np.array(twist, dtype=np.float64)
        return True

    def stop(self, decel_mps2: float) -> bool:
        self.commands.append(("stop", ()))
        self.command[:] = 0.0
        self.target = None  # speedStop ends a moveL too
        return not (self.safety_bits & 0b100)

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        self.commands.append(("move", tuple(pose)))
        if self.refuse:
            return False
        self.command[:] = 0.0
        self.target = np.array(pose[:3], dtype=np.float64)
        return True

    def zero_force_sensor(self) -> bool:
        self.commands.append(("zero", ()))
        self.zero_ref_n = self.force_n + self.offset_n
        return True

    def prepare(self) -> None:
        self.commands.append(("prepare", ()))

    def halt(self) -> bool:
        self.commands.append(("halt", ()))
        self.command[:] = 0.0
        self.target = None
        return True

    def stop_move(self, decel_mps2: float) -> None:
        self.commands.append(("stop_move", ()))
        self.target = None


def _v6(values: Sequence[float]) -> Vector6:
    v = [float(x) for x in values]
    return (v[0], v[1], v[2], v[3], v[4], v[5])
