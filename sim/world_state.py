"""The world's ground truth at one instant (what the feed streams and tests compare with)."""

from __future__ import annotations

from dataclasses import dataclass

#: Number of barometers (taxels) in the fingertip; channel order 0..5 (docs/hardware.md §3).
TAXEL_COUNT = 6


@dataclass(frozen=True, kw_only=True)
class GroundTruth:
    """The fingertip's true state at one instant. Frames: base (z up); torques about the TCP.

    ``contact_wrench`` is the environment's force/torque on the tool (pressing down on the
    surface gives +Fz), before the F/T sensor's offset and noise.
    """

    pressure_kpa: tuple[float, ...]
    temperature_c: float
    tcp_pose: tuple[float, ...]
    tcp_twist: tuple[float, ...]
    contact_wrench: tuple[float, ...]
    normal_force_n: float
    contact_point: tuple[float, ...]
    in_contact: bool
    slipping_translational: bool
    slipping_rotational: bool

    @property
    def slipping(self) -> bool:
        return self.slipping_translational or self.slipping_rotational


@dataclass(frozen=True, kw_only=True)
class WorldState(GroundTruth):
    """Ground truth after a world step, at world time `time_s`."""

    time_s: float
