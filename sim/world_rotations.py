"""Rotation helpers (rotation vectors as UR uses them, matrices, Rodrigues' formula)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]

_EPS = 1e-12


def cross3(a: Vec, b: Vec) -> Vec:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def skew(v: Vec) -> Mat:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotvec_to_matrix(rotvec: Vec) -> Mat:
    """Rodrigues: the rotation matrix of a rotation vector (axis * angle, rad)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < _EPS:
        return np.eye(3) + skew(rotvec)
    k = skew(rotvec / angle)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def matrix_to_rotvec(rot: Mat) -> Vec:
    """The rotation vector of a rotation matrix, angle in [0, pi]."""
    r = rot.tolist()
    ax, ay, az = r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]
    cos_angle = min(max((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos_angle)
    if angle < 1e-9:
        return np.array([ax / 2.0, ay / 2.0, az / 2.0])
    if math.pi - angle < 1e-4:
        # Near pi the antisymmetric part vanishes: the axis comes from the symmetric part,
        # its sign from what is left of the antisymmetric part.
        diag = [(r[i][i] + 1.0) / 2.0 for i in range(3)]
        col = max(range(3), key=lambda i: diag[i])
        axis = [(r[i][col] + (1.0 if i == col else 0.0)) / 2.0 for i in range(3)]
        norm = math.sqrt(sum(x * x for x in axis))
        sign = -1.0 if axis[0] * ax + axis[1] * ay + axis[2] * az < 0.0 else 1.0
        return np.array([sign * x / norm * angle for x in axis])
    scale = angle / (2.0 * math.sin(angle))
    return np.array([ax * scale, ay * scale, az * scale])


def pose_to_matrix(pose: Vec) -> tuple[Vec, Mat]:
    """Split a UR pose [x, y, z, rx, ry, rz] into position and rotation matrix."""
    return np.asarray(pose[:3], dtype=float).copy(), rotvec_to_matrix(np.asarray(pose[3:6]))


def matrix_to_pose(position: Vec, rot: Mat) -> Vec:
    return np.concatenate([position, matrix_to_rotvec(rot)])


def integrate_rotation(rot: Mat, omega: Vec, dt_s: float) -> Mat:
    """Rotate by the base-frame angular velocity omega for dt (exact for constant omega)."""
    result: Mat = rotvec_to_matrix(omega * dt_s) @ rot
    return result


def rotation_error(current: Mat, target: Mat) -> Vec:
    """The base-frame rotation vector that takes `current` to `target`."""
    return matrix_to_rotvec(target @ current.T)
