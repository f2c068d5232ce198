"""Vectorised rotations: rotation vectors (UR's axis·angle) ↔ unit quaternions (w, x, y, z)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]


def rotvec_to_quat(r: F64) -> F64:
    angle = np.linalg.norm(r, axis=1)
    small = angle < 1e-9
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(angle / 2) / np.where(small, 1.0, angle))
    return np.column_stack([np.cos(angle / 2), r * k[:, None]])


def quat_to_rotvec(q: F64) -> F64:
    q = np.where(q[:, :1] < 0, -q, q)
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2 * np.arctan2(s, q[:, 0])
    small = s < 1e-12
    k = np.where(small, 2.0 / np.where(q[:, 0] == 0, 1.0, q[:, 0]), angle / np.where(small, 1.0, s))
    return q[:, 1:] * k[:, None]


def rotvec_to_matrix(r: F64) -> F64:
    """(n, 3, 3) rotation matrices of rotation vectors."""
    w, x, y, z = rotvec_to_quat(r).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def interpolate_poses(t_src: I64, poses: F64, t: I64) -> F64:
    """Poses (x y z rx ry rz) at times `t`: position linearly, orientation by normalised lerp."""
    out = np.empty((t.size, 6))
    for j in range(3):
        out[:, j] = np.interp(t, t_src, poses[:, j])
    q = rotvec_to_quat(poses[:, 3:])
    # q and -q are one rotation: keep consecutive quaternions on one hemisphere
    flip = (
        np.cumsum(np.concatenate([[0], (np.einsum("ij,ij->i", q[1:], q[:-1]) < 0).astype(np.int64)])) % 2 == 1
    )
    q[flip] = -q[flip]
    qi = np.column_stack([np.interp(t, t_src, q[:, j]) for j in range(4)])
    qi /= np.linalg.norm(qi, axis=1, keepdims=True)
    out[:, 3:] = quat_to_rotvec(qi)
    return out
