"""The simulator's vector types and 3-vector helpers; the rotation maths is schemas.rotations'."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from schemas.rotations import (
    integrate_rotation,
    matrix_to_pose,
    matrix_to_rotvec,
    pose_to_matrix,
    rotation_error,
    rotvec_to_matrix,
)

__all__ = [
    "Mat",
    "Vec",
    "cross3",
    "integrate_rotation",
    "matrix_to_pose",
    "matrix_to_rotvec",
    "pose_to_matrix",
    "rotation_error",
    "rotvec_to_matrix",
]

Vec = NDArray[np.float64]
Mat = NDArray[np.float64]


def cross3(a: Vec, b: Vec) -> Vec:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
