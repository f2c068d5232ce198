"""The fingertip-frame transform against known rotations, lever arms and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from labeller.kinematics import SensorKinematics, rotate, rotvec_to_matrix, sensor_kinematics


@pytest.mark.parametrize(
    ("rotvec", "matrix"),
    [
        ((0.0, 0.0, 0.0), np.eye(3)),
        ((math.pi, 0.0, 0.0), np.diag([1.0, -1.0, -1.0])),
        ((0.0, 0.0, math.pi / 2), np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])),
        ((0.0, math.pi / 2, 0.0), np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])),
    ],
)
def test_rotvec_to_matrix_known_rotations(rotvec: tuple[float, float, float], matrix: np.ndarray) -> None:
    np.testing.assert_allclose(rotvec_to_matrix(np.array([rotvec])), matrix[None], atol=1e-12)


def test_small_angles_are_continuous() -> None:
    tiny = np.array([[1e-9, -2e-9, 3e-9], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(rotvec_to_matrix(tiny), Rotation.from_rotvec(tiny).as_matrix(), atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-6.0, 6.0), min_size=9, max_size=9))
def test_matches_scipy(values: list[float]) -> None:
    rotvec = np.array(values[:3])[None]
    vector = np.array(values[3:6])[None]
    expected = Rotation.from_rotvec(rotvec).as_matrix()
    np.testing.assert_allclose(rotvec_to_matrix(rotvec), expected, atol=1e-12)
    np.testing.assert_allclose(rotate(rotvec, vector), (expected[0] @ vector[0])[None], atol=1e-10)
    np.testing.assert_allclose(
        rotate(rotvec, vector, inverse=True), (expected[0].T @ vector[0])[None], atol=1e-10
    )


def _kin(
    pose_rotvec: tuple[float, ...],
    speed: list[float],
    force: list[float],
    sensor_to_tcp: tuple[float, ...] = (0.0,) * 6,
) -> SensorKinematics:
    pose = np.array([[0.1, 0.2, 0.3, *pose_rotvec]])
    return sensor_kinematics(pose, np.array([speed]), np.array([force + [0.0] * 3]), sensor_to_tcp)


def test_tcp_pointing_down_flips_y_z_of_twist_and_force() -> None:
    kin = _kin((math.pi, 0.0, 0.0), [0.01, 0.02, 0.03, 0.0, 0.0, 0.5], [0.0, 0.0, 5.0])
    np.testing.assert_allclose(kin.velocity_mps[0], [0.01, -0.02, -0.03], atol=1e-15)
    np.testing.assert_allclose(kin.omega_radps[0], [0.0, 0.0, -0.5], atol=1e-15)
    np.testing.assert_allclose(kin.force_n[0], [0.0, 0.0, -5.0], atol=1e-14)
    assert kin.tangential_speed_mps[0] == pytest.approx(math.hypot(0.01, 0.02))


def test_lever_arm_adds_omega_cross_r() -> None:
    # Sensor 10 cm along the TCP x axis; the TCP turns about z at 1 rad/s: the sensor moves along +y.
    kin = _kin(
        (0.0, 0.0, 0.0),
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        sensor_to_tcp=(0.1, 0.0, 0.0, 0.0, 0.0, 0.0),
    )
    np.testing.assert_allclose(kin.velocity_mps[0], [0.0, 0.1, 0.0], atol=1e-15)


def test_sensor_rotation_in_tcp_frame() -> None:
    # Sensor frame turned +90 deg about the TCP z axis: TCP +x is sensor -y.
    kin = _kin(
        (0.0, 0.0, 0.0),
        [0.02, 0.0, 0.0, 0.0, 0.0, 0.3],
        [0.0, 0.0, 2.0],
        sensor_to_tcp=(0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2),
    )
    np.testing.assert_allclose(kin.velocity_mps[0], [0.0, -0.02, 0.0], atol=1e-15)
    np.testing.assert_allclose(kin.omega_radps[0], [0.0, 0.0, 0.3], atol=1e-15)


def test_general_case_matches_scipy_composition() -> None:
    rng = np.random.default_rng(7)
    n = 200
    rotvec = rng.normal(size=(n, 3))
    pose = np.concatenate([rng.normal(size=(n, 3)), rotvec], axis=1)
    speed, force = rng.normal(size=(n, 6)), rng.normal(size=(n, 6))
    offset = (0.01, -0.02, 0.05, 0.1, -0.2, 0.3)
    kin = sensor_kinematics(pose, speed, force, offset)
    base_tcp = Rotation.from_rotvec(rotvec)
    base_sensor = base_tcp * Rotation.from_rotvec(offset[3:])
    v_origin = speed[:, :3] + np.cross(speed[:, 3:], base_tcp.apply(offset[:3]))
    np.testing.assert_allclose(kin.velocity_mps, base_sensor.inv().apply(v_origin), atol=1e-12)
    np.testing.assert_allclose(kin.omega_radps, base_sensor.inv().apply(speed[:, 3:]), atol=1e-12)
    np.testing.assert_allclose(kin.force_n, base_sensor.inv().apply(force[:, :3]), atol=1e-12)
