"""From a wrist sensor's reading to the environment's wrench on the fingertip, in the base frame.

The sensor (a Robotiq FT300 between flange and fingertip) reports, in its own frame and about its
own origin, the load the tool puts on its tool plate: the contact wrench carried to the sensor plus
the tool's weight, plus a bias of its own (docs/ft300.md, "Mounting and compensation"). With R the
sensor's orientation in the base frame (the TCP's orientation times the mounting rotation), m and c
the tool's mass and centre of mass (sensor frame), r the fingertip's position (sensor frame) and
g = (0, 0, -9.81) m/s² in the base frame:

    reading = [Rᵀ F + m Rᵀg,  r × Rᵀ F + Rᵀ M + c × m Rᵀg] + bias

where F, M are the environment's force and moment on the fingertip (about it, base frame), the
convention of the controller's `actual_TCP_force`. A tare at rest out of contact (F = M = 0) gives
the bias as the reading minus the weight at the tare's orientation; afterwards the weight is
removed at the current orientation, so the tare stays right when the fingertip tilts. With no tool
mass configured, only the tare removes the weight (the thesis's assumption: the orientation does
not change during a trial).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from recorder.errors import RecorderConfigError
from recorder.interp import Vector6
from schemas.rotations import Mat3, Vec3, apply3, apply3_transposed, compose3, matrix3

GRAVITY_MPS2 = 9.80665


def _finite(name: str, values: Sequence[float], n: int) -> None:
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise RecorderConfigError(f"{name} must be {n} finite numbers, got {list(values)!r}")


# Plain floats: the sync loop maps a reading per robot sample (125-500 Hz).
def _cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@dataclass(frozen=True, kw_only=True)
class FtMount:
    """How the sensor sits on the arm and what hangs from it (rig file `[force]`)."""

    rotation: Vec3 = (0.0, 0.0, 0.0)  # sensor axes in the TCP frame (rotation vector, rad)
    tip_m: Vec3 = (0.0, 0.0, 0.0)  # the fingertip (the TCP) in the sensor frame [m]
    tool_mass_kg: float = 0.0  # what hangs below the sensor; 0: the tare alone removes the weight
    tool_cog_m: Vec3 = (0.0, 0.0, 0.0)  # its centre of mass in the sensor frame [m]

    def __post_init__(self) -> None:
        _finite("force mounting rotation", self.rotation, 3)
        _finite("force tip_m", self.tip_m, 3)
        _finite("force tool_cog_m", self.tool_cog_m, 3)
        if not (math.isfinite(self.tool_mass_kg) and 0.0 <= self.tool_mass_kg <= 20.0):
            raise RecorderConfigError(f"force tool_mass_kg must be within 0..20 kg, got {self.tool_mass_kg}")

    @functools.cached_property
    def _rotation_matrix(self) -> Mat3:
        return matrix3(self.rotation)

    def sensor_rotation(self, tcp_pose: Sequence[float]) -> Mat3:
        """The sensor's orientation in the base frame at this TCP pose."""
        tcp = matrix3(tcp_pose[3:6])
        return tcp if self.rotation == (0.0, 0.0, 0.0) else compose3(tcp, self._rotation_matrix)

    def weight(self, rotation: Mat3) -> Vector6:
        """The tool's weight as the sensor reads it (sensor frame, about its origin)."""
        m = self.tool_mass_kg
        force = apply3_transposed(rotation, (0.0, 0.0, -m * GRAVITY_MPS2))
        return (*force, *_cross(self.tool_cog_m, force))


@dataclass(frozen=True, kw_only=True)
class FtTare:
    """A tare at rest out of contact: the bias it found and how well it was measured."""

    bias: Vector6  # reading minus the tool's weight at the tare's orientation (sensor frame)
    reading: Vector6  # the mean raw reading [N, N·m]
    spread: Vector6  # standard deviation of each component over the readings
    readings: int
    stamp_ns: int  # host monotonic time of the last reading in it
    tcp_pose: Vector6  # where it was taken


def _vector6(values: Sequence[float]) -> Vector6:
    v = [float(x) for x in values]
    return (v[0], v[1], v[2], v[3], v[4], v[5])


def make_tare(
    readings: Sequence[Sequence[float]], tcp_pose: Sequence[float], mount: FtMount, stamp_ns: int
) -> FtTare:
    """The tare from raw readings taken at rest, out of contact, at `tcp_pose`."""
    if not readings:
        raise RecorderConfigError("a tare needs at least one reading")
    raw = np.asarray(readings, dtype=np.float64)
    mean = raw.mean(axis=0)
    weight = mount.weight(mount.sensor_rotation(tcp_pose))
    return FtTare(
        bias=_vector6([a - b for a, b in zip(mean.tolist(), weight, strict=True)]),
        reading=_vector6(mean.tolist()),
        spread=_vector6(raw.std(axis=0).tolist()),
        readings=len(raw),
        stamp_ns=stamp_ns,
        tcp_pose=_vector6(tcp_pose),
    )


def fingertip_wrench(
    reading: Sequence[float], tcp_pose: Sequence[float], mount: FtMount, tare: FtTare | None
) -> Vector6:
    """The environment's force and moment on the fingertip (about it), in the base frame."""
    rot = mount.sensor_rotation(tcp_pose)
    bias = tare.bias if tare is not None else (0.0,) * 6
    load = [r - w - b for r, w, b in zip(reading, mount.weight(rot), bias, strict=True)]
    force_s = load[:3]
    arm = _cross(mount.tip_m, force_s)
    moment_tip_s = (load[3] - arm[0], load[4] - arm[1], load[5] - arm[2])
    return (*apply3(rot, force_s), *apply3(rot, moment_tip_s))
