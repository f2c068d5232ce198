"""Where the surface is drawn: metadata first, then the first contact, then the simulator default."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rerun as rr

from sim.synthetic_maneuver import trial_info
from viewer import SurfaceGeometry, ViewerError, surface_archetype, surface_geometry
from viewer.surfaces import SIM_SURFACE_TOP_M, find_surface_top

XYZ = np.array([[0.4, -0.3, 0.21], [0.41, -0.3, 0.1995], [0.45, -0.3, 0.1995]])
CONTACT = np.array([False, True, True])


def test_top_from_configuration_wins() -> None:
    config = {"sim": {"world": {"surface": "sphere", "surface_top_m": [0.1, 0.2, 0.3]}}}
    geometry = surface_geometry(
        trial_info("t", "sphere"), configuration=config, tcp_xyz_m=XYZ, in_contact=CONTACT
    )
    assert (geometry.top_m, geometry.source) == ((0.1, 0.2, 0.3), "metadata")
    assert geometry.centre_m == pytest.approx((0.1, 0.2, 0.3 - 0.0381))


def test_top_from_first_contact_then_default() -> None:
    geometry = surface_geometry(trial_info("t"), tcp_xyz_m=XYZ, in_contact=CONTACT)
    assert (geometry.top_m, geometry.source) == ((0.41, -0.3, 0.1995), "contact")
    geometry = surface_geometry(trial_info("t"), tcp_xyz_m=XYZ, in_contact=np.zeros(3, dtype=bool))
    assert (geometry.top_m, geometry.source) == (SIM_SURFACE_TOP_M, "default")


def test_nested_lists_and_bad_values_are_searched() -> None:
    assert find_surface_top({"runs": [{"surface_top_m": [1, 2, 3]}]}) == (1.0, 2.0, 3.0)
    assert find_surface_top({"surface_top_m": [1, 2], "x": {"surface_top_m": "up"}}) is None
    assert find_surface_top(None) is None


def test_shapes_per_surface_kind() -> None:
    plane = surface_archetype(surface_geometry(trial_info("t")))
    sphere = surface_archetype(surface_geometry(trial_info("t", "sphere")))
    cylinder = surface_archetype(surface_geometry(trial_info("t", "cylinder", "x")))
    assert isinstance(plane, rr.Boxes3D)
    assert isinstance(sphere, rr.Ellipsoids3D)
    assert isinstance(cylinder, rr.Cylinders3D)
    turn = cylinder.rotation_axis_angles.as_arrow_array()[0]  # type: ignore[union-attr]
    assert turn["axis"].as_py() == pytest.approx([0.0, 1.0, 0.0])  # x axis: z turned about y
    assert turn["angle"].as_py() == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kind": "cone"}, "surface kind must be one of planar, sphere, cylinder"),
        ({"kind": "sphere"}, "a sphere surface needs a radius > 0 m"),
        ({"kind": "cylinder", "radius_m": 0.05, "axis": "z"}, "a cylinder's axis must be x or y"),
        ({"kind": "planar", "top_m": (0.0, math.nan, 0.0)}, "surface top must be 3 finite coordinates"),
    ],
)
def test_geometry_is_validated(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"top_m": (0.0, 0.0, 0.2)} | kwargs
    with pytest.raises(ViewerError, match=message):
        SurfaceGeometry(**args)  # type: ignore[arg-type]
