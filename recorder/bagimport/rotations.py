"""Poses of a bag's time series resampled at other times; the rotation maths is schemas.rotations'."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from schemas.rotations import interpolate_rotvec_series
from schemas.rotations import quat_to_rotvec_rows as quat_to_rotvec
from schemas.rotations import rotvec_to_matrix_rows as rotvec_to_matrix

__all__ = ["interpolate_poses", "quat_to_rotvec", "rotvec_to_matrix"]

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]


def interpolate_poses(t_src: I64, poses: F64, t: I64) -> F64:
    """Poses (x y z rx ry rz) at times `t`: position linearly, orientation by slerp."""
    out = np.empty((t.size, 6))
    for j in range(3):
        out[:, j] = np.interp(t, t_src, poses[:, j])
    out[:, 3:] = interpolate_rotvec_series(t_src, poses[:, 3:], t)
    return out
