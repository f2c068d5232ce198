"""Pure interpolation of robot state, on arrays: vectors linearly here, orientations by slerp in
`schemas.rotations` (`interpolate_rotvec_rows`, `interpolate_pose_rows`).

Every function works on rows (one fraction per row); a live tick passes one or two rows, a
replay tick ~100.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Vector6 = tuple[float, float, float, float, float, float]
FloatRows = npt.NDArray[np.float64]  # (n, k)
FloatColumn = npt.NDArray[np.float64]  # (n,)


def lerp(a: FloatRows, b: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise linear interpolation: row i is `a[i]` at u[i] = 0 and `b[i]` at u[i] = 1."""
    if a.shape != b.shape:
        raise ValueError(f"cannot interpolate arrays of shapes {a.shape} and {b.shape}")
    out: FloatRows = a + (b - a) * u[:, None]
    return out
