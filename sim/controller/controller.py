"""The emulated UR10 controller: state, motion, F/T sensor, script runtime, one cycle at a time.

`Controller.step(k)` is called by the rig at the k-th controller deadline (125 Hz on CB3,
500 Hz on e-Series). It runs the script's register loop, advances the motion model with the
last force reading, steps the world at the new TCP pose and refreshes the RTDE state.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from sim.controller.ft_sensor import ESTIMATES, IDEAL_ESTIMATE, FtSensor, TcpForceModel
from sim.controller.motion import MotionConfig, MotionModel
from sim.controller.rtde_fields import ControllerVersion
from sim.controller.script_runtime import ScriptRuntime
from sim.controller.state import ControllerState
from sim.world_rotations import Mat, Vec

_log = logging.getLogger(__name__)

Generation = Literal["cb3", "e-series"]

#: The version each generation reports (docs/hardware.md §6, pitfall 6).
DEFAULT_VERSIONS: dict[str, str] = {"cb3": "3.15.7.106331", "e-series": "5.11.1.108318"}
#: UR10's protective-stop force limit (N), a common safety configuration default.
PROTECTIVE_FORCE_LIMIT_N = 150.0
HOME_POSE = (0.40, -0.30, 0.25, np.pi, 0.0, 0.0)


class WorldLike(Protocol):
    """What the controller needs from the world model."""

    def step(self, position: Vec, rot: Mat, v: Vec, w: Vec, dt_s: float) -> Vec:
        """Advance the world at the new TCP state; returns the true wrench on the tool."""
        ...

    def reset(self) -> None: ...


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """Which controller to emulate and its motion limits."""

    generation: Generation = "cb3"
    version: str = ""
    home_pose: tuple[float, ...] = HOME_POSE
    motion: MotionConfig = field(default_factory=MotionConfig)
    seed: int = 0
    protective_force_limit_n: float = PROTECTIVE_FORCE_LIMIT_N
    # "documented": actual_TCP_force as coarse as UR documents it for the generation;
    # "ideal": kinder than any UR, only for tests of emulator mechanics (sim/controller/ft_sensor.py).
    tcp_force_model: TcpForceModel = "documented"

    def __post_init__(self) -> None:
        if self.generation not in DEFAULT_VERSIONS:
            raise ValueError(f"Controller generation {self.generation!r} is not one of cb3, e-series.")
        parsed = ControllerVersion.parse(self.resolved_version)
        if parsed.is_e_series != (self.generation == "e-series"):
            raise ValueError(
                f"Version {self.resolved_version} does not belong to a {self.generation} controller."
            )
        if self.tcp_force_model not in ("documented", "ideal"):
            raise ValueError(f"tcp_force_model {self.tcp_force_model!r} is not one of documented, ideal.")
        if len(self.home_pose) != 6:
            raise ValueError("ControllerConfig.home_pose must have 6 values.")

    @property
    def resolved_version(self) -> str:
        return self.version or DEFAULT_VERSIONS[self.generation]

    @property
    def rate_hz(self) -> float:
        return 500.0 if self.generation == "e-series" else 125.0


class Controller:
    """One emulated controller bound to one world."""

    def __init__(self, config: ControllerConfig, world: WorldLike) -> None:
        self.config = config
        self.version = ControllerVersion.parse(config.resolved_version)
        self.rate_hz = config.rate_hz
        self.dt_s = 1.0 / self.rate_hz
        self.world = world
        self.state = ControllerState()
        home = np.asarray(config.home_pose, dtype=float)
        self.motion = MotionModel.at_pose(config.motion, home)
        spec = IDEAL_ESTIMATE if config.tcp_force_model == "ideal" else ESTIMATES[config.generation]
        self.ft = FtSensor(np.random.default_rng([config.seed, 7]), spec, self.dt_s)
        self.script = ScriptRuntime(self.state, self.motion, zero_ft=self._zero_ft)
        self._true_wrench = np.zeros(6)
        self.cycle = 0
        self._publish()

    # -- safety ---------------------------------------------------------------------------

    def protective_stop(self, reason: str) -> None:
        if self.state.protective_stop:
            return
        _log.warning("protective stop: %s", reason)
        self.state.protective_stop = True
        self.motion.halt()
        self.script.pause()

    def clear_protective_stop(self) -> None:
        if not self.state.protective_stop:
            return
        self.state.protective_stop = False
        self.script.resume()

    @property
    def true_wrench(self) -> Vec:
        """The world's contact wrench on the tool this cycle (base frame, about the TCP)."""
        return self._true_wrench

    def _zero_ft(self) -> None:
        self.ft.zero(self._true_wrench)

    def reset(self) -> None:
        """Back to the home pose at rest, safety cleared, F/T reference dropped."""
        self.motion = MotionModel.at_pose(self.config.motion, np.asarray(self.config.home_pose))
        self.script.motion = self.motion
        self.state.protective_stop = False
        self.script.resume()
        self.ft.reset()
        self.world.reset()

    # -- the cycle ------------------------------------------------------------------------

    def step(self, cycle: int) -> None:
        """Controller cycle `cycle` (its timestamp is cycle / rate)."""
        self.cycle = cycle
        self.script.step(self.dt_s)
        self.motion.step(self.dt_s, self.ft.zeroed)
        m = self.motion
        self._true_wrench = self.world.step(m.position, m.rot, m.v, m.w, self.dt_s)
        self.ft.update(self._true_wrench, m.v)
        force_n = float(np.linalg.norm(self._true_wrench[:3]))
        if force_n > self.config.protective_force_limit_n:
            self.protective_stop(f"contact force {force_n:.0f} N exceeds the limit")
        self._publish()

    def _publish(self) -> None:
        s = self.state
        s.timestamp_s = round(self.cycle * self.dt_s, 6)
        pose = self.motion.pose
        twist = self.motion.twist
        s.tcp_pose = pose.tolist()
        s.tcp_speed = twist.tolist()
        s.target_tcp_pose = s.tcp_pose
        s.target_tcp_speed = s.tcp_speed
        s.tcp_force = self.ft.zeroed.tolist()
        s.ft_raw_wrench = self.ft.raw.tolist()
        s.execution_time_s = 0.2
