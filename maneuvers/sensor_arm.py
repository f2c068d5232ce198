"""The arm with its force read from a wrist sensor: what the executor regulates on (issue 19).

`SensorArm` wraps any `Arm` and replaces each state's `tcp_force` with the wrist sensor's newest
reading, mapped to the fingertip at that state's pose (`recorder.ft_stream.FtStream.wrench`), so the
executor, its PID, contact detection and the safety envelope's force limit all act on the sensor.
Zeroing the force takes the sensor's tare at rest (and zeroes the controller's estimate too, so
`/robot/state` is zeroed as before). A sensor that stops answering (no reading for `stale_ms`)
makes the read fail like a lost arm link: the executor stops the maneuver (`connection_lost`);
regulating on a stale force would press blind. Stopping never needs the sensor.
"""

from __future__ import annotations

import dataclasses
import logging

from maneuvers.arm import Arm, ArmState, DelegatingArm
from maneuvers.force_sources import reading_lag_s
from recorder.ft_mount import FtTare
from recorder.ft_stream import FtStream

_log = logging.getLogger(__name__)

#: How long the tare averages the sensor at rest: 20 readings at 100 Hz (noise / 4.5).
TARE_S = 0.2


class SensorArm(DelegatingArm):
    """An `Arm` whose force is the wrist sensor's (motion goes to the arm unchanged)."""

    def __init__(self, arm: Arm, sensor: FtStream) -> None:
        super().__init__(arm)
        self.sensor = sensor
        self.zeroed_by = f"executor: {sensor.name} tare (mean over {TARE_S:g} s) at rest at the start pose"

    @property
    def force_lag_s(self) -> float:
        """How late the sensor reports a force (the executor and the jogger's approach model
        count it: maneuvers.executor.covering_force_lag)."""
        return max(reading_lag_s("ft300"), super().force_lag_s)

    @property
    def tare(self) -> FtTare | None:
        return self.sensor.tare_value

    def _with_force(self, state: ArmState) -> ArmState:
        return dataclasses.replace(state, tcp_force=self.sensor.wrench(state.tcp_pose))

    def read(self) -> ArmState:
        return self._with_force(self.arm.read())

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        return self._with_force(self.arm.read_new(previous_controller_s, until_ns, poll_s))

    def zero_force_sensor(self) -> bool:
        pose = self.arm.read().tcp_pose
        self.sensor.take_tare(pose, TARE_S)
        if not self.arm.zero_force_sensor():  # the controller's estimate: recorded, not used
            _log.warning("the controller refused zeroFtSensor; its own force estimate stays unzeroed")
        return True
