"""Curved-surface contact model: height rate = derivative of the contact height; the normal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maneuvers.errors import ManeuverError
from maneuvers.surfaces import SurfaceModel, surface_model

SPHERE = SurfaceModel(surface="sphere", radius_m=0.0381, fingertip_radius_m=0.025)


def _height(lateral_m: float, reach_m: float) -> float:
    return math.sqrt(reach_m**2 - lateral_m**2) - reach_m


def test_plane_has_no_model() -> None:
    assert surface_model("planar", None, 0.025) is None
    assert surface_model("sphere", 0.0381, 0.025) == SPHERE


@pytest.mark.parametrize("x", [0.0, 0.005, 0.015])
def test_sphere_rate_is_the_height_derivative(x: float) -> None:
    v = 0.1
    reach = 0.0381 + 0.025
    expected = (_height(x + 1e-6, reach) - _height(x - 1e-6, reach)) / 2e-6 * v
    got = SPHERE.height_rate(np.array([x, 0.0, 0.0]), np.array([v, 0.0, 0.0]))
    assert got == pytest.approx(expected, rel=1e-4, abs=1e-9)
    if x > 0:  # moving back toward the apex, the surface rises
        assert SPHERE.height_rate(np.array([x, 0.0, 0.0]), np.array([-v, 0.0, 0.0])) > 0


def test_sphere_normal_tilts_toward_the_offset() -> None:
    np.testing.assert_allclose(SPHERE.normal(np.zeros(3)), [0, 0, 1])
    n = SPHERE.normal(np.array([0.01, 0.0, -0.001]))
    assert n[0] == pytest.approx(0.01 / SPHERE.reach_m)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    # Friction along the tangent has no component on the normal.
    tangent = np.array([n[2], 0.0, -n[0]])
    assert float(n @ (5.0 * n + 2.0 * tangent)) == pytest.approx(5.0)


def test_cylinder_ignores_motion_along_its_axis() -> None:
    cx = SurfaceModel(surface="cylinder-x", radius_m=0.0508, fingertip_radius_m=0.025)
    cy = SurfaceModel(surface="cylinder-y", radius_m=0.0508, fingertip_radius_m=0.025)
    along_x = (np.array([0.01, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]))
    assert cx.height_rate(*along_x) == 0.0
    assert cy.height_rate(*along_x) < 0.0
    np.testing.assert_allclose(cx.normal(along_x[0]), [0, 0, 1])
    across = (np.array([0.0, 0.01, 0.0]), np.array([0.0, 0.1, 0.0]))
    assert cx.height_rate(*across) == pytest.approx(cy.height_rate(*along_x))


def test_bad_surfaces() -> None:
    with pytest.raises(ManeuverError, match="No contact model"):
        SurfaceModel(surface="cone", radius_m=0.01, fingertip_radius_m=0.025)
    with pytest.raises(ManeuverError, match="needs its radius"):
        surface_model("sphere", None, 0.025)
