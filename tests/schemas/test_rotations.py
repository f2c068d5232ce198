"""The one rotation module against SciPy's `Rotation` as the reference, including near 0 and π."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from schemas import rotations as rot

RNG = np.random.default_rng(7)


def _rotvecs(n: int) -> np.ndarray:
    """Random rotation vectors, with the awkward angles (0, tiny, just under π) among them."""
    axes = RNG.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = RNG.uniform(0.0, math.pi, n)
    angles[:4] = (0.0, 1e-9, 1e-5, math.pi - 1e-7)
    out: np.ndarray = axes * angles[:, None]
    return out


R = _rotvecs(200)


def test_matrices_match_scipy() -> None:
    truth = Rotation.from_rotvec(R).as_matrix()
    np.testing.assert_allclose([rot.rotvec_to_matrix(r) for r in R], truth, atol=1e-14)
    np.testing.assert_allclose(rot.rotvec_to_matrix_rows(R), truth, atol=1e-14)
    nested = rot.rotvec_to_matrix_rows(R[:6].reshape(2, 3, 3))
    np.testing.assert_allclose(nested, truth[:6].reshape(2, 3, 3, 3))


def test_matrix_to_rotvec_round_trips_up_to_pi() -> None:
    for r in R:
        back = rot.matrix_to_rotvec(rot.rotvec_to_matrix(r))
        # near π the two forms r and -r are one rotation: compare the rotations
        np.testing.assert_allclose(rot.rotvec_to_matrix(back), rot.rotvec_to_matrix(r), atol=1e-9)
        assert np.linalg.norm(back) <= math.pi + 1e-12
    np.testing.assert_allclose(rot.matrix_to_rotvec_rows(rot.rotvec_to_matrix_rows(R[4:])), R[4:], atol=1e-9)


def test_quaternions_match_scipy_scalar_first() -> None:
    truth = Rotation.from_rotvec(R).as_quat(scalar_first=True)
    np.testing.assert_allclose([rot.rotvec_to_quat(r) for r in R], truth, atol=1e-15)
    np.testing.assert_allclose(rot.rotvec_to_quat_rows(R), truth, atol=1e-15)
    np.testing.assert_allclose(rot.quat_to_rotvec_rows(truth), R, atol=1e-9)
    assert rot.quat_to_rotvec((1.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


def test_slerp_is_the_constant_rate_path_between_two_orientations() -> None:
    r0, r1 = R[10:60], R[60:110]
    u = RNG.uniform(0.0, 1.0, len(r0))
    a, b = Rotation.from_rotvec(r0), Rotation.from_rotvec(r1)
    truth = (a * Rotation.from_rotvec((a.inv() * b).as_rotvec() * u[:, None])).as_matrix()
    got = rot.interpolate_rotvec_rows(r0, r1, u)
    np.testing.assert_allclose(rot.rotvec_to_matrix_rows(got), truth, atol=1e-12)
    for i in range(len(u)):
        one = rot.interpolate_rotvec(r0[i], r1[i], float(u[i]))
        np.testing.assert_allclose(rot.rotvec_to_matrix(one), truth[i], atol=1e-12)


def test_interpolation_keeps_the_first_inputs_form_near_pi() -> None:
    # The controller may report an orientation near π in either form; no flip in the output.
    r0 = (0.0, 0.0, math.pi - 1e-3)
    r1 = (0.0, 0.0, -(math.pi - 1e-3))  # 2 mrad further on, written the other way round
    mid = rot.interpolate_rotvec(r0, r1, 0.5)
    assert mid[2] == pytest.approx(math.pi, abs=1e-9)
    rows = rot.interpolate_rotvec_rows(np.array([r0]), np.array([r1]), np.array([0.5]))
    assert rows[0, 2] == pytest.approx(math.pi, abs=1e-9)


def test_series_interpolation_holds_at_the_ends_and_hits_the_samples() -> None:
    t_src = np.array([0, 10, 20], dtype=np.int64)
    r = R[20:23]
    got = rot.interpolate_rotvec_series(t_src, r, np.array([-5, 0, 10, 20, 25], dtype=np.int64))
    np.testing.assert_allclose(got, r[[0, 0, 1, 2, 2]], atol=1e-12)
    one = rot.interpolate_rotvec_series(t_src[:1], r[:1], np.array([-5, 5], dtype=np.int64))
    np.testing.assert_allclose(one, r[[0, 0]])


def test_plain_float_matrices_compose_and_apply_like_numpy() -> None:
    a, b, v = R[30], R[31], RNG.normal(size=3)
    ma, mb = rot.matrix3(a), rot.matrix3(b)
    np.testing.assert_allclose(rot.compose3(ma, mb), np.array(ma) @ np.array(mb), atol=1e-15)
    np.testing.assert_allclose(rot.apply3(ma, v), np.array(ma) @ v, atol=1e-15)
    np.testing.assert_allclose(rot.apply3_transposed(ma, v), np.array(ma).T @ v, atol=1e-15)
    truth = (Rotation.from_rotvec(a) * Rotation.from_rotvec(b)).as_matrix()
    np.testing.assert_allclose(rot.rotvec_to_matrix_rows(rot.compose_rows(a, b))[0], truth, atol=1e-12)


def test_rotate_rows_broadcasts_and_inverts() -> None:
    v = RNG.normal(size=(len(R), 2, 3))
    m = Rotation.from_rotvec(R).as_matrix()
    np.testing.assert_allclose(rot.rotate_rows(R[:, None, :], v), np.einsum("nij,nkj->nki", m, v), atol=1e-14)
    back = rot.rotate_rows(R[:, None, :], rot.rotate_rows(R[:, None, :], v), inverse=True)
    np.testing.assert_allclose(back, v, atol=1e-14)


def test_integration_at_constant_rate_is_exact() -> None:
    omega, dt = np.array([0.0, 0.0, 1.0]), 0.01
    m = np.eye(3)
    for _ in range(100):
        m = rot.integrate_rotation(m, omega, dt)
    np.testing.assert_allclose(rot.matrix_to_rotvec(m), (0.0, 0.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(rot.rotation_error(np.eye(3), m), (0.0, 0.0, 1.0), atol=1e-12)


def test_row_maths_takes_read_only_rows() -> None:
    """A one-row column of a polars frame is a read-only view; scipy's compiled Rotation refused it
    (the live view's labelling of a one-sample batch failed)."""
    rows = np.array([[0.1, -0.2, 3.0]])
    frozen = rows.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(rot.rotvec_to_matrix_rows(frozen), rot.rotvec_to_matrix_rows(rows))
    np.testing.assert_array_equal(rot.compose_rows(frozen, frozen), rot.compose_rows(rows, rows))
