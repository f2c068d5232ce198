"""Contact geometry: the fingertip's rubber dome against a fixed surface, and surface texture.

The fingertip's outer rubber surface is a sphere of radius ``R_f`` whose apex is the TCP; the
sensor (= TCP) frame's z axis is the outward normal, so the dome's centre sits at
``tcp - R_f * z``. Against a plane, a sphere or a cylinder the closest-point problem is exact:
the contact normal points from the surface to the dome centre, the penetration is the overlap
of the two radii, and the relative curvature radii give the (Hertz) patch semi-axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Final

import numpy as np

from sim.world_rotations import Vec, cross3

SURFACES: Final = ("planar", "sphere", "cylinder-x", "cylinder-y")

_AXES: Final = {"cylinder-x": np.array([1.0, 0.0, 0.0]), "cylinder-y": np.array([0.0, 1.0, 0.0])}


@dataclass(frozen=True)
class ContactGeometry:
    """Where and how deep the undeformed dome overlaps the surface (overlap < 0: a gap)."""

    overlap_m: float
    normal: Vec
    point: Vec
    t1: Vec
    t2: Vec
    radius1_m: float
    radius2_m: float

    @property
    def effective_radius_m(self) -> float:
        return math.sqrt(self.radius1_m * self.radius2_m)


def _tangent_basis(normal: Vec, hint: Vec) -> tuple[Vec, Vec]:
    t1 = hint - normal * float(hint @ normal)
    norm = float(np.linalg.norm(t1))
    if norm < 1e-9:
        t1 = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t1 = t1 - normal * float(t1 @ normal)
        norm = float(np.linalg.norm(t1))
    t1 = t1 / norm
    return t1, cross3(normal, t1)


def _combined(r_f: float, r_s: float) -> float:
    return 1.0 / (1.0 / r_f + 1.0 / r_s)


@dataclass(frozen=True, kw_only=True)
class Surface:
    """A fixed surface whose top (plane, or apex) is at ``top`` in the base frame."""

    kind: str
    top: Vec
    radius_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SURFACES:
            raise ValueError(f"Surface {self.kind!r} is not one of {', '.join(SURFACES)}.")
        if self.kind != "planar" and self.radius_m <= 0:
            raise ValueError(f"A {self.kind} surface needs a positive radius.")

    def contact(self, dome_centre: Vec, dome_radius_m: float, x_hint: Vec) -> ContactGeometry:
        """The dome's contact with this surface; `x_hint` orients the tangent basis."""
        r_f = dome_radius_m
        if self.kind == "planar":
            normal = np.array([0.0, 0.0, 1.0])
            overlap = r_f - float(dome_centre[2] - self.top[2])
            point = np.array([dome_centre[0], dome_centre[1], self.top[2]])
            t1, t2 = _tangent_basis(normal, x_hint)
            return ContactGeometry(overlap, normal, point, t1, t2, r_f, r_f)
        centre = self.top - np.array([0.0, 0.0, self.radius_m])
        if self.kind == "sphere":
            d = dome_centre - centre
            axis_hint = x_hint
        else:
            axis = _AXES[self.kind]
            d = dome_centre - centre
            d = d - axis * float(d @ axis)
            axis_hint = axis
        distance = float(np.linalg.norm(d))
        normal = d / distance if distance > 1e-12 else np.array([0.0, 0.0, 1.0])
        overlap = r_f + self.radius_m - distance
        point = dome_centre - normal * (distance - self.radius_m)
        t1, t2 = _tangent_basis(normal, axis_hint)
        combined = _combined(r_f, self.radius_m)
        if self.kind == "sphere":
            return ContactGeometry(overlap, normal, point, t1, t2, combined, combined)
        # t1 runs along the cylinder axis (only the dome is curved there).
        return ContactGeometry(overlap, normal, point, t1, t2, r_f, combined)


@dataclass(frozen=True)
class Texture:
    """Seeded micro-texture: a sum of plane waves over the surface's (x, y).

    ``height`` perturbs the indentation; ``friction`` scales the friction coefficient. Both are
    functions of where the patch is on the surface, so they vary only while the patch slides.
    """

    kx: Vec
    ky: Vec
    phase: Vec
    height_amp_m: Vec
    friction_amp: Vec

    @classmethod
    def random(
        cls,
        rng: np.random.Generator,
        *,
        height_rms_m: float,
        friction_rms: float,
        waves: int = 6,
        wavelength_m: tuple[float, float] = (0.0004, 0.002),
    ) -> Texture:
        wavelength = rng.uniform(*wavelength_m, waves)
        angle = rng.uniform(0.0, math.pi, waves)
        k = 2.0 * math.pi / wavelength
        weights = rng.uniform(0.5, 1.0, waves)
        scale = math.sqrt(2.0 / float(np.sum(weights**2)))  # RMS of a sum of sines
        return cls(
            kx=k * np.cos(angle),
            ky=k * np.sin(angle),
            phase=rng.uniform(0.0, 2.0 * math.pi, waves),
            height_amp_m=weights * scale * height_rms_m,
            friction_amp=weights * scale * friction_rms,
        )

    def sample(self, x: float, y: float) -> tuple[float, float, float, float]:
        """(height m, d height/dx, d height/dy, friction factor) at a surface point."""
        height = dhx = dhy = friction = 0.0
        for kx, ky, phase, amp, famp in self._waves:
            arg = kx * x + ky * y + phase
            s, c = math.sin(arg), math.cos(arg)
            height += amp * s
            dhx += amp * c * kx
            dhy += amp * c * ky
            friction += famp * s
        return height, dhx, dhy, 1.0 + friction

    @cached_property
    def _waves(self) -> list[tuple[float, float, float, float, float]]:
        return list(zip(self.kx.tolist(), self.ky.tolist(), self.phase.tolist(),
                        self.height_amp_m.tolist(), self.friction_amp.tolist(), strict=True))  # fmt: skip
