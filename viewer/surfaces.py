"""The surface under the fingertip, for the 3D view: where it is and the Rerun shape that draws it.

The trial metadata says which surface it was (planar, sphere r = 38.1 mm, cylinder r = 50.8 mm with
its axis along x or y) but not where it stood. Its top point (the plane, or the sphere's or
cylinder's apex, base frame) is taken, in order, from a `surface_top_m` entry anywhere in the
software configuration (the simulator's `WorldConfig` field of that name), from the TCP position at
the first sample in contact (the fingertip's apex touches the top there), or from the simulator's
default placement.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeGuard

import numpy as np
import numpy.typing as npt
import rerun as rr

from schemas.metadata import TrialInfo
from schemas.vocabulary import CYLINDER_AXES, STANDARD_RADIUS_M, SURFACE_KINDS
from viewer.errors import ViewerError

#: The simulator's default surface top (sim.world.WorldConfig.surface_top_m), base frame.
SIM_SURFACE_TOP_M: Final = (0.40, -0.30, 0.200)
SOURCES: Final = ("metadata", "contact", "default")
_COLOR: Final = (150, 160, 175, 110)
_PLATE_THICKNESS_M: Final = 0.004
_MARGIN_M: Final = 0.03


def describe(geometry: SurfaceGeometry) -> str:
    """ "planar", "sphere (r = 38.1 mm)", "cylinder (r = 50.8 mm, axis x)"."""
    if geometry.kind == "planar":
        return "planar"
    size = f"r = {1000 * float(geometry.radius_m or 0.0):.1f} mm"
    return f"cylinder ({size}, axis {geometry.axis})" if geometry.kind == "cylinder" else f"sphere ({size})"


@dataclass(frozen=True, kw_only=True)
class SurfaceGeometry:
    """A surface's kind, size and top point (base frame, metres); `source` says where top came from."""

    kind: str
    top_m: tuple[float, float, float]
    radius_m: float | None = None
    axis: str | None = None
    source: str = "default"
    half_extent_m: float = 0.08  # half-width of the drawn plate, or half-length of the cylinder

    def __post_init__(self) -> None:
        if self.kind not in SURFACE_KINDS:
            raise ViewerError(f"surface kind must be one of {', '.join(SURFACE_KINDS)}, got {self.kind!r}.")
        if len(self.top_m) != 3 or not all(math.isfinite(v) for v in self.top_m):
            raise ViewerError(f"surface top must be 3 finite coordinates in metres, got {self.top_m!r}.")
        if self.kind != "planar" and (self.radius_m is None or not self.radius_m > 0):
            raise ViewerError(f"a {self.kind} surface needs a radius > 0 m, got {self.radius_m!r}.")
        if self.kind == "cylinder" and self.axis not in CYLINDER_AXES:
            raise ViewerError(f"a cylinder's axis must be x or y, got {self.axis!r}.")
        if self.source not in SOURCES:
            raise ViewerError(f"surface source must be one of {', '.join(SOURCES)}, got {self.source!r}.")
        if not self.half_extent_m > 0:
            raise ViewerError(f"surface half extent must be > 0 m, got {self.half_extent_m!r}.")

    @property
    def centre_m(self) -> tuple[float, float, float]:
        """The centre of the drawn shape: below the top by the radius (or half the plate)."""
        depth = _PLATE_THICKNESS_M / 2 if self.kind == "planar" else float(self.radius_m or 0.0)
        x, y, z = self.top_m
        return (x, y, z - depth)


def find_surface_top(configuration: Mapping[str, Any] | None) -> tuple[float, float, float] | None:
    """A `surface_top_m` triple anywhere in a (nested) configuration mapping, if one is there."""
    if not configuration:
        return None
    stack: list[Any] = [configuration]
    while stack:
        item = stack.pop()
        if isinstance(item, Mapping):
            value = item.get("surface_top_m")
            if _is_point(value):
                return (float(value[0]), float(value[1]), float(value[2]))
            stack.extend(item.values())
        elif isinstance(item, list | tuple):
            stack.extend(item)
    return None


def _is_point(value: object) -> TypeGuard[Sequence[float]]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        return False
    return all(isinstance(v, int | float) and math.isfinite(v) for v in value)


def surface_geometry(
    trial: TrialInfo,
    *,
    configuration: Mapping[str, Any] | None = None,
    tcp_xyz_m: npt.NDArray[np.float64] | None = None,
    in_contact: npt.NDArray[np.bool_] | None = None,
) -> SurfaceGeometry:
    """The surface of `trial`, placed from the configuration, the first contact or the sim default."""
    top = find_surface_top(configuration)
    source = "metadata"
    if top is None and tcp_xyz_m is not None and in_contact is not None:
        touching = np.flatnonzero(in_contact & np.isfinite(tcp_xyz_m).all(axis=1))
        if touching.size:
            first = tcp_xyz_m[touching[0]]
            top, source = (float(first[0]), float(first[1]), float(first[2])), "contact"
    if top is None:
        top, source = SIM_SURFACE_TOP_M, "default"
    radius = trial.surface_radius_m
    if trial.surface != "planar" and radius is None:
        radius = STANDARD_RADIUS_M[trial.surface]
    return SurfaceGeometry(
        kind=trial.surface,
        top_m=top,
        radius_m=radius,
        axis=trial.surface_axis if trial.surface == "cylinder" else None,
        source=source,
        half_extent_m=_half_extent(top, tcp_xyz_m),
    )


def _half_extent(top: Sequence[float], tcp_xyz_m: npt.NDArray[np.float64] | None) -> float:
    """Half the plate width: enough to hold the TCP path's horizontal extent around the top."""
    if tcp_xyz_m is None or tcp_xyz_m.size == 0:
        return 0.08
    xy = tcp_xyz_m[:, :2]
    xy = xy[np.isfinite(xy).all(axis=1)]
    if xy.size == 0:
        return 0.08
    reach = float(np.max(np.abs(xy - np.asarray(top[:2])))) + _MARGIN_M
    return float(min(max(reach, 0.05), 1.0))


def surface_archetype(geometry: SurfaceGeometry) -> rr.Boxes3D | rr.Ellipsoids3D | rr.Cylinders3D:
    """The Rerun shape drawing the surface (static; base frame, metres)."""
    centre = [geometry.centre_m]
    if geometry.kind == "planar":
        half = geometry.half_extent_m
        return rr.Boxes3D(
            centers=centre,
            half_sizes=[(half, half, _PLATE_THICKNESS_M / 2)],
            colors=[_COLOR],
            fill_mode="solid",
        )
    radius = float(geometry.radius_m or 0.0)
    if geometry.kind == "sphere":
        return rr.Ellipsoids3D(
            centers=centre, half_sizes=[(radius, radius, radius)], colors=[_COLOR],
            fill_mode="solid",
        )  # fmt: skip
    # Rerun's cylinders run along z: turn them onto x (about y) or y (about x).
    turn = (0.0, 1.0, 0.0) if geometry.axis == "x" else (1.0, 0.0, 0.0)
    return rr.Cylinders3D(
        lengths=[2 * geometry.half_extent_m],
        radii=[radius],
        centers=centre,
        rotation_axis_angles=[rr.RotationAxisAngle(axis=turn, degrees=90.0)],
        colors=[_COLOR],
        fill_mode="solid",
    )
