"""Interpolation of robot state: linear vectors, rotation-vector slerp (checked against scipy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from recorder.interp import (
    closest_rotvec,
    fraction,
    interpolate_pose,
    interpolate_poses,
    interpolate_rotvec,
    lerp,
    lerp6,
    lerp_rows,
    quat_to_rotvec,
    rotvec_to_quat,
)

coord = st.floats(-3.0, 3.0, allow_nan=False)
rotvec = st.tuples(coord, coord, coord).filter(lambda r: math.dist(r, (0, 0, 0)) < math.pi - 1e-3)
unit = st.floats(0.0, 1.0)


def same_rotation(r0: tuple[float, ...], r1: tuple[float, ...], atol: float = 1e-9) -> bool:
    a = Rotation.from_rotvec(r0)
    b = Rotation.from_rotvec(r1)
    return bool((a.inv() * b).magnitude() < atol)


def test_fraction_clamps_and_handles_equal_times() -> None:
    assert fraction(0, 10, 5) == 0.5
    assert fraction(0, 10, -5) == 0.0
    assert fraction(0, 10, 20) == 1.0
    assert fraction(7, 7, 7) == 0.0


def test_lerp_endpoints_and_midpoint() -> None:
    a, b = (0.0, 1.0, -2.0), (2.0, 3.0, 2.0)
    assert lerp(a, b, 0.0) == a
    assert lerp(a, b, 1.0) == b
    assert lerp(a, b, 0.5) == (1.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="lengths 3 and 2"):
        lerp(a, b[:2], 0.5)
    assert lerp6((0.0,) * 6, (6.0,) * 6, 0.25) == (1.5,) * 6


@given(rotvec)
def test_rotvec_quaternion_round_trip(r: tuple[float, float, float]) -> None:
    q = rotvec_to_quat(r)
    assert math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    assert np.allclose(quat_to_rotvec(q), r, atol=1e-9)


def test_small_angles_are_exact_enough() -> None:
    r = (1e-9, -2e-9, 3e-10)
    assert np.allclose(quat_to_rotvec(rotvec_to_quat(r)), r, rtol=1e-6, atol=1e-18)
    assert quat_to_rotvec((1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


@settings(max_examples=200)
@given(rotvec, rotvec, unit)
def test_slerp_matches_scipy(r0: tuple[float, ...], r1: tuple[float, ...], u: float) -> None:
    expected = Slerp([0.0, 1.0], Rotation.from_rotvec([r0, r1]))([u])[0].as_rotvec()
    assert same_rotation(interpolate_rotvec(r0, r1, u), tuple(expected), atol=1e-7)


def test_endpoints_are_returned_in_the_inputs_form() -> None:
    r0, r1 = (0.1, 0.2, 0.3), (0.4, -0.1, 0.2)
    assert interpolate_rotvec(r0, r1, 0.0) == r0
    assert np.allclose(interpolate_rotvec(r0, r1, 1.0), r1, atol=1e-12)


def test_near_pi_follows_the_short_arc_without_flipping() -> None:
    # Both are rotations of ~π about z; UR may report them with opposite signs.
    r0 = (0.0, 0.0, math.pi - 0.01)
    r1 = (0.0, 0.0, -(math.pi - 0.01))  # = +π + 0.01 about z: 0.02 rad away, not 2π − 0.02
    mid = interpolate_rotvec(r0, r1, 0.5)
    assert same_rotation(mid, (0.0, 0.0, math.pi))
    assert mid[2] > 0  # in r0's form, not the flipped one
    assert math.isclose(abs(mid[2]), math.pi, abs_tol=1e-9)


def test_closest_rotvec_picks_equivalent_form_nearest_the_reference() -> None:
    r = (0.0, 0.0, -3.0)
    alt = closest_rotvec(r, (0.0, 0.0, 3.1))
    assert same_rotation(alt, r)
    assert math.isclose(alt[2], 2 * math.pi - 3.0)
    assert closest_rotvec(r, (0.0, 0.0, -2.9)) == r
    assert closest_rotvec((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)) == (0.0, 0.0, 0.0)


def test_pose_interpolates_position_linearly_and_orientation_by_slerp() -> None:
    p0 = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
    p1 = (0.2, -0.2, 0.3, 0.0, 0.0, 1.0)
    mid = interpolate_pose(p0, p1, 0.5)
    assert np.allclose(mid[:3], (0.1, -0.1, 0.2))
    assert np.allclose(mid[3:], (0.0, 0.0, 0.5))
    with pytest.raises(ValueError, match="6-vectors"):
        interpolate_pose(p0[:5], p1, 0.5)


_rotvec_parts = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(-1e-7, 1e-7),  # the small-angle series
    st.sampled_from([0.0, math.pi / math.sqrt(3), -math.pi / math.sqrt(3)]),  # |r| = π
)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
            st.lists(_rotvec_parts, min_size=3, max_size=3),
            st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
            st.lists(_rotvec_parts, min_size=3, max_size=3),
            st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0, 1e-9])),
        ),
        min_size=1,
        max_size=20,
    )
)
def test_rows_equal_the_scalar_pose_interpolation(rows: list[tuple[list[float], ...]]) -> None:
    p0 = np.array([r[0] + r[1] for r in rows])
    p1 = np.array([r[2] + r[3] for r in rows])
    u = np.array([r[4] for r in rows], dtype=np.float64)
    got = interpolate_poses(p0, p1, u)
    triples = list(zip(p0.tolist(), p1.tolist(), u.tolist(), strict=True))
    expected = np.array([interpolate_pose(a, b, k) for a, b, k in triples])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(lerp_rows(p0, p1, u), np.array([lerp(a, b, k) for a, b, k in triples]))
