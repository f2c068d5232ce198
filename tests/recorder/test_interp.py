"""Interpolation of robot state: linear vectors, rotation-vector slerp (checked against scipy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from recorder.interp import lerp
from schemas.rotations import closest_rotvec_rows as closest_rotvecs
from schemas.rotations import interpolate_pose_rows as interpolate_poses
from schemas.rotations import interpolate_rotvec_rows as interpolate_rotvecs
from schemas.rotations import quat_to_rotvec
from schemas.rotations import quat_to_rotvec_rows as quats_to_rotvecs
from schemas.rotations import rotvec_to_quat_rows as rotvecs_to_quats

coord = st.floats(-3.0, 3.0, allow_nan=False)
rotvec = st.tuples(coord, coord, coord).filter(lambda r: math.dist(r, (0, 0, 0)) < math.pi - 1e-3)
unit = st.floats(0.0, 1.0)


def rows(*vectors: tuple[float, ...]) -> np.ndarray:
    return np.array(vectors, dtype=np.float64)


def same_rotation(r0: np.ndarray, r1: np.ndarray, atol: float = 1e-9) -> bool:
    a = Rotation.from_rotvec(r0)
    b = Rotation.from_rotvec(r1)
    return bool(np.all((a.inv() * b).magnitude() < atol))


def test_lerp_endpoints_and_midpoint() -> None:
    a, b = rows((0.0, 1.0, -2.0)), rows((2.0, 3.0, 2.0))
    assert lerp(a, b, np.array([0.0])).tolist() == a.tolist()
    assert lerp(a, b, np.array([1.0])).tolist() == b.tolist()
    assert lerp(a, b, np.array([0.5])).tolist() == [[1.0, 2.0, 0.0]]
    with pytest.raises(ValueError, match="shapes"):
        lerp(a, b[:, :2], np.array([0.5]))
    assert lerp(np.zeros((2, 6)), np.full((2, 6), 6.0), np.array([0.25, 0.5])).tolist() == [
        [1.5] * 6,
        [3.0] * 6,
    ]


@given(rotvec)
def test_rotvec_quaternion_round_trip(r: tuple[float, float, float]) -> None:
    q = rotvecs_to_quats(rows(r))
    assert math.isclose(float(np.sum(q * q)), 1.0, rel_tol=1e-12)
    assert np.allclose(quats_to_rotvecs(q), [r], atol=1e-9)
    assert np.allclose(quat_to_rotvec(tuple(q[0].tolist())), r, atol=1e-9)  # type: ignore[arg-type]


def test_small_angles_are_exact_enough() -> None:
    r = rows((1e-9, -2e-9, 3e-10))
    assert np.allclose(quats_to_rotvecs(rotvecs_to_quats(r)), r, rtol=1e-6, atol=1e-18)
    assert quats_to_rotvecs(rows((1.0, 0.0, 0.0, 0.0))).tolist() == [[0.0, 0.0, 0.0]]
    assert quat_to_rotvec((1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(rotvec, rotvec, unit)
def test_slerp_matches_scipy(r0: tuple[float, ...], r1: tuple[float, ...], u: float) -> None:
    expected = Slerp([0.0, 1.0], Rotation.from_rotvec([r0, r1]))([u]).as_rotvec()
    assert same_rotation(interpolate_rotvecs(rows(r0), rows(r1), np.array([u])), expected, atol=1e-7)


_rotvec_parts = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(-1e-7, 1e-7),  # the small-angle series
    st.sampled_from([0.0, math.pi / math.sqrt(3), -math.pi / math.sqrt(3)]),  # |r| = π
)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(_rotvec_parts, min_size=3, max_size=3),
            st.lists(_rotvec_parts, min_size=3, max_size=3),
            st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0, 1e-9])),
        ),
        min_size=1,
        max_size=20,
    )
)
def test_many_rows_at_once_match_scipy_at_the_edges(
    cases: list[tuple[list[float], list[float], float]],
) -> None:
    """Rows of tiny angles, half turns and endpoints, interpolated together, each as scipy's slerp."""
    r0 = np.array([c[0] for c in cases])
    r1 = np.array([c[1] for c in cases])
    u = np.array([c[2] for c in cases], dtype=np.float64)
    got = interpolate_rotvecs(r0, r1, u)
    for i in range(len(cases)):
        expected = Slerp([0.0, 1.0], Rotation.from_rotvec([r0[i], r1[i]]))([u[i]]).as_rotvec()
        assert same_rotation(got[i : i + 1], expected, atol=1e-7)
    assert np.array_equal(got[u == 0.0], r0[u == 0.0])  # the first input, in its own form


def test_endpoints_are_returned_in_the_inputs_form() -> None:
    r0, r1 = rows((0.1, 0.2, 0.3)), rows((0.4, -0.1, 0.2))
    assert interpolate_rotvecs(r0, r1, np.array([0.0])).tolist() == r0.tolist()
    assert np.allclose(interpolate_rotvecs(r0, r1, np.array([1.0])), r1, atol=1e-12)


def test_near_pi_follows_the_short_arc_without_flipping() -> None:
    # Both are rotations of ~π about z; UR may report them with opposite signs.
    r0 = rows((0.0, 0.0, math.pi - 0.01))
    r1 = rows((0.0, 0.0, -(math.pi - 0.01)))  # = +π + 0.01 about z: 0.02 rad away, not 2π − 0.02
    mid = interpolate_rotvecs(r0, r1, np.array([0.5]))
    assert same_rotation(mid, rows((0.0, 0.0, math.pi)))
    assert mid[0, 2] > 0  # in r0's form, not the flipped one
    assert math.isclose(abs(mid[0, 2]), math.pi, abs_tol=1e-9)


def test_closest_rotvec_picks_equivalent_form_nearest_the_reference() -> None:
    r = rows((0.0, 0.0, -3.0))
    alt = closest_rotvecs(r, rows((0.0, 0.0, 3.1)))
    assert same_rotation(alt, r)
    assert math.isclose(alt[0, 2], 2 * math.pi - 3.0)
    assert closest_rotvecs(r, rows((0.0, 0.0, -2.9))).tolist() == r.tolist()
    assert closest_rotvecs(rows((0.0, 0.0, 0.0)), rows((1.0, 1.0, 1.0))).tolist() == [[0.0, 0.0, 0.0]]


def test_pose_interpolates_position_linearly_and_orientation_by_slerp() -> None:
    p0 = rows((0.0, 0.0, 0.1, 0.0, 0.0, 0.0))
    p1 = rows((0.2, -0.2, 0.3, 0.0, 0.0, 1.0))
    mid = interpolate_poses(p0, p1, np.array([0.5]))
    assert np.allclose(mid[0, :3], (0.1, -0.1, 0.2))
    assert np.allclose(mid[0, 3:], (0.0, 0.0, 0.5))
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        interpolate_poses(p0[:, :5], p1, np.array([0.5]))
