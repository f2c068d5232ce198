"""Helpers for the maneuver tests on the simulated rig (real ur-rtde client, emulated UR10)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maneuvers.arm import Arm, DelegatingArm, UrArm, base_to_sensor
from maneuvers.executor import CycleRecord, ExecutionResult, ExecutorConfig, ManeuverExecutor
from maneuvers.force import ForceConfig
from maneuvers.paths import AsteriskSpec, Pauses, Phase, Profile, Segment, asterisk
from maneuvers.safety import SafetyLimits
from maneuvers.sensor_arm import SensorArm
from maneuvers.surfaces import surface_model
from schemas.vocabulary import standard_radius_m
from sim.launcher import SimRig
from slipkit.devices import open_ft300, sim_ft300_mount, sim_ft300_url

START = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)  # 5 mm above the simulated surfaces' top
SAFETY = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
CONFIG = ExecutorConfig(safety=SAFETY, force=ForceConfig(approach_speed_mps=0.01), move_speed_mps=0.1)
SHORT = Pauses(before_s=0.3, turn_s=0.1, between_s=0.2, after_s=0.2)


@contextmanager
def ur_arm(rig: SimRig) -> Iterator[SensorArm]:
    """ur-rtde's control and receive interfaces on the rig, regulating on the rig's FT300 (as the
    thesis did: the emulated CB3's own estimate is as coarse as UR documents); closed after."""
    arm = UrArm(rig.robot_host)
    arm.connect()
    try:
        with open_ft300(sim_ft300_url(rig.ft300_urcap_address), sim_ft300_mount()) as sensor:
            yield SensorArm(arm, sensor)
    finally:
        arm.close()


def rig_ft300(rig: SimRig) -> dict[str, Any]:
    """RigEndpoints' wrist-sensor fields for the rig's FT300 (through its URCap port)."""
    url = sim_ft300_url(rig.ft300_urcap_address)
    return {"force_url": url, "open_wrench": lambda: open_ft300(url, sim_ft300_mount())}


def strokes(speed_mps: float, directions: tuple[float, ...] = (0.0, 135.0)) -> Profile:
    return asterisk(AsteriskSpec(speed_mps=speed_mps, stroke_length_m=0.012, accel_mps2=1.0,
                                 directions_deg=directions, pauses=SHORT))  # fmt: skip


def run(arm: Arm, profile: Profile, target_n: float, surface: str = "planar",
        config: ExecutorConfig = CONFIG) -> tuple[ExecutionResult, list[CycleRecord]]:  # fmt: skip
    records: list[CycleRecord] = []
    executor = ManeuverExecutor(arm, config, on_cycle=records.append)
    model = surface_model(surface, standard_radius_m(surface), 0.025)
    return executor.run(profile, target_n, start_pose=START, surface=model), records


STARVED_S = 0.03  # a cycle this late (about 4 periods) means the machine starved the loop or the rig


#: The force sensor's reader or the emulated sensor starved past its staleness limit: on a loaded
#: machine the emulator (a process of the rig) misses its frames, which a real FT300 never does.
STALE_FORCE = "no fresh reading from the ft300"


def starved(result: ExecutionResult) -> bool:
    """The machine, not the code under test, spoiled this run: a late cycle or a starved sensor."""
    return result.max_cycle_gap_s > STARVED_S or STALE_FORCE in result.message


def run_on_time(arm: Arm, profile: Profile, target_n: float, surface: str = "planar",
                attempts: int = 3) -> tuple[ExecutionResult, list[CycleRecord]]:  # fmt: skip
    """`run`, repeated (up to `attempts`) while a starved loop spoils the run: on a loaded 2-core
    machine a 100 ms stall of this process or of the rig moves the arm on its last command, which
    no controller can undo; the result reports it as `max_cycle_gap_s` (or the stale sensor's
    refusal). The last attempt's result stands, starved or not."""
    for _ in range(attempts - 1):
        result, records = run(arm, profile, target_n, surface)
        if not starved(result):
            return result, records
    return run(arm, profile, target_n, surface)


def moving_average(values: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    kernel = np.ones(n) / n
    smoothed: NDArray[np.float64] = np.convolve(values, kernel, mode="valid")
    return smoothed


def slide_forces(records: list[CycleRecord]) -> NDArray[np.float64]:
    return np.array([r.measured_force_n for r in records if r.phase is Phase.SLIDE])


def cruise(seg: Segment, records: list[CycleRecord], lag_s: float = 0.02) -> list[CycleRecord]:
    """Records of the slide `seg` where the plan holds its peak speed (the arm `lag_s` behind)."""
    ramp = seg.peak / seg.accel
    lo, hi = seg.start_s + ramp + lag_s, seg.end_s - ramp
    return [r for r in records if lo <= r.profile_time_s <= hi]


def sensor_velocity(record: CycleRecord) -> NDArray[np.float64]:
    return base_to_sensor(record.state.tcp_speed, record.state.tcp_pose)[:3]


class StopDuringStroke(DelegatingArm):
    """The real arm, plus the rig's protective stop raised on the n-th stroke command."""

    def __init__(self, arm: Arm, rig: SimRig, n: int) -> None:
        super().__init__(arm)
        self.rig, self.n = rig, n
        self.stroke_commands = 0

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        if abs(twist[0]) > 0.01:
            self.stroke_commands += 1
            if self.stroke_commands == self.n:
                self.rig.faults.protective_stop()
        return self.arm.speed(twist, accel_mps2)

    def close(self) -> None:
        close = getattr(self.arm, "close", None)  # a UrArm's; a SensorArm's arm is closed by its owner
        if close is not None:
            close()
