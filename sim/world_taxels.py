"""Taxel pressures from the contact loads: elastic half-space kernels under the rubber.

The contact patch is an ellipse (Hertz semi-axes ``sqrt(R_i * overlap)``) sampled by a fixed
unit-disk quadrature with Hertz weights ``sqrt(1 - rho^2)``; each sample carries its share of the
normal load and of the rubber's shear load (translational, plus the torsional couple spread as a
circulation about the patch centre). The stress a barometer at depth ``d`` below a sample feels
is Boussinesq's ``3 P d^3 / (2 pi R^5)`` for the normal part and Cerruti's
``3 d^2 (Q . r) / (2 pi R^5)`` for the tangential part (compression ahead of the shear load).
The patch is displaced by the rubber's shear and rotated by its twist, so sticking shifts the
distribution and rotational slip twists it.

Channel layout (docs/hardware.md §3), sensor frame +x right, +y up::

    top row:     5  4  3
    bottom row:  0  1  2
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from sim.world_rotations import Mat, Vec
from sim.world_state import TAXEL_COUNT

#: (column, row) of each channel 0..5: column 0..2 left to right, row 0 bottom, 1 top.
CHANNEL_GRID: Final = ((0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1))
_GRID_N = 7


def taxel_positions(pitch_x_m: float, pitch_y_m: float) -> Vec:
    """(6, 2) sensor-frame x, y of channels 0..5."""
    return np.array([((col - 1) * pitch_x_m, (row - 0.5) * pitch_y_m) for col, row in CHANNEL_GRID])


def _disk_quadrature() -> tuple[Vec, Vec, Vec]:
    ticks = (np.arange(_GRID_N) - (_GRID_N - 1) / 2) * (2.0 / _GRID_N)
    xi, eta = np.meshgrid(ticks, ticks)
    rho2 = xi**2 + eta**2
    inside = rho2 < 1.0
    weights = np.sqrt(1.0 - rho2[inside])
    return xi[inside], eta[inside], weights / weights.sum()


@dataclass(frozen=True)
class PatchLoads:
    """Everything the pressure field needs about the contact, in the base frame."""

    centre: Vec
    normal: Vec
    t1: Vec
    t2: Vec
    semi_axis1_m: float
    semi_axis2_m: float
    twist_rad: float
    normal_n: float
    shear_n: Vec
    torsion_nm: float


class TaxelField:
    """Maps patch loads to the stress increase at each barometer (kPa)."""

    def __init__(self, *, pitch_x_m: float, pitch_y_m: float, depth_m: float) -> None:
        self.positions = taxel_positions(pitch_x_m, pitch_y_m)
        self.depth_m = depth_m
        self._xi, self._eta, self._w = _disk_quadrature()

    def pressures_kpa(self, loads: PatchLoads, tcp_position: Vec, tcp_rot: Mat) -> Vec:
        """Stress increase (kPa) at channels 0..5; zeros for a patch without load."""
        if loads.normal_n <= 0.0:
            return np.zeros(TAXEL_COUNT)
        c, s = math.cos(loads.twist_rad), math.sin(loads.twist_rad)
        u = loads.semi_axis1_m * self._xi
        v = loads.semi_axis2_m * self._eta
        ur, vr = c * u - s * v, s * u + c * v
        offsets = np.outer(ur, loads.t1) + np.outer(vr, loads.t2)  # (n, 3) from the centre
        points = loads.centre + offsets
        local = (points - tcp_position) @ tcp_rot  # sensor frame
        w = self._w
        spread = float(np.sum(w * (ur**2 + vr**2)))
        n = loads.normal
        circulation = np.stack(
            [
                n[1] * offsets[:, 2] - n[2] * offsets[:, 1],
                n[2] * offsets[:, 0] - n[0] * offsets[:, 2],
                n[0] * offsets[:, 1] - n[1] * offsets[:, 0],
            ],
            axis=1,
        )
        shear_world = np.outer(w, loads.shear_n)
        if spread > 1e-14:
            shear_world = shear_world + np.outer(w * loads.torsion_nm / spread, [1.0, 1.0, 1.0]) * (
                circulation
            )
        shear_local = (shear_world @ tcp_rot)[:, :2]
        depth = np.maximum(local[:, 2] + self.depth_m, 0.3 * self.depth_m)
        dx = self.positions[None, :, 0] - local[:, None, 0]
        dy = self.positions[None, :, 1] - local[:, None, 1]
        d = depth[:, None]
        r5 = (dx * dx + dy * dy + d * d) ** 2.5
        normal = (loads.normal_n * w)[:, None] * d
        tangential = shear_local[:, 0:1] * dx + shear_local[:, 1:2] * dy
        stress_pa = np.sum(3.0 * d * d * (normal + tangential) / (2.0 * math.pi * r5), axis=0)
        result: Vec = stress_pa / 1000.0
        return result
