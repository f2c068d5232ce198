"""Contact geometry of curved surfaces: the height feedforward and the contact normal.

Sliding a rounded fingertip (radius R_f) over a sphere or a cylinder (radius R_s) at constant
indentation keeps the fingertip's centre at a fixed distance L = R_f + R_s from the surface's
centre (or axis), so the TCP height must follow h(p) = sqrt(L² - r(p)²) - L, where r is the
lateral offset from the apex. The PID alone would lag that curve by newtons at 10 cm/s (its
acceleration v²/L is far above what the force loop can track); the feedforward supplies the
height rate and the PID corrects what remains (an off-apex start, model error).

Off the apex the contact normal tilts, and the force along the fingertip's axis mixes the normal
force with friction (whose sign flips at every stroke reversal). The normal force is therefore
measured along the modelled contact normal, where friction has no component.

The contact point at the start of the maneuver is taken as the apex, with the surface normal
along base +z; displacements and velocities are in the base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from maneuvers.errors import ManeuverError

_AXES = {"cylinder-x": np.array([1.0, 0.0]), "cylinder-y": np.array([0.0, 1.0])}
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, kw_only=True)
class SurfaceModel:
    """A sphere or a cylinder under a rounded fingertip."""

    surface: str  # sphere, cylinder-x, cylinder-y
    radius_m: float
    fingertip_radius_m: float

    def __post_init__(self) -> None:
        if self.surface not in ("sphere", *_AXES):
            raise ManeuverError(f"No contact model for the surface {self.surface!r}.")
        if not (self.radius_m > 0 and self.fingertip_radius_m >= 0):
            raise ManeuverError(
                f"The {self.surface} model needs positive radii, got {self.radius_m!r} and "
                f"{self.fingertip_radius_m!r}."
            )

    @property
    def reach_m(self) -> float:
        """Distance from the surface's centre (axis) to the fingertip's centre."""
        return self.radius_m + self.fingertip_radius_m

    def _lateral(self, vector: NDArray[np.float64]) -> NDArray[np.float64]:
        """The horizontal part that matters: all of it on a sphere, across the axis otherwise."""
        lateral = np.array(vector[:2], dtype=np.float64)
        axis = _AXES.get(self.surface)
        if axis is not None:
            lateral -= axis * float(axis @ lateral)
        return lateral

    def _vertical(self, lateral: NDArray[np.float64]) -> float | None:
        below = self.reach_m**2 - float(lateral @ lateral)
        return math.sqrt(below) if below > (0.05 * self.reach_m) ** 2 else None

    def height_rate(self, moved: NDArray[np.float64], velocity: NDArray[np.float64]) -> float:
        """dz/dt of the TCP [m/s] that keeps the indentation while moving at `velocity`."""
        lateral = self._lateral(moved)
        vertical = self._vertical(lateral)
        if vertical is None:
            return 0.0  # far off the surface's top: no sensible model
        return -float(lateral @ self._lateral(velocity)) / vertical

    def normal(self, moved: NDArray[np.float64]) -> NDArray[np.float64]:
        """The outward surface normal at the contact [unit, base frame]."""
        lateral = self._lateral(moved)
        vertical = self._vertical(lateral)
        if vertical is None:
            return _UP.copy()
        n = np.array([lateral[0], lateral[1], vertical])
        unit: NDArray[np.float64] = n / float(np.linalg.norm(n))
        return unit


def surface_model(surface: str, radius_m: float | None, fingertip_radius_m: float) -> SurfaceModel | None:
    """The contact model of a curved surface, or None for a plane."""
    if surface == "planar":
        return None
    if radius_m is None:
        raise ManeuverError(f"The {surface} model needs its radius.")
    return SurfaceModel(surface=surface, radius_m=radius_m, fingertip_radius_m=fingertip_radius_m)
