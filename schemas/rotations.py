"""Rotations, said once: rotation vectors (UR's axis·angle) ↔ matrices and quaternions, slerp, composition.

UR poses are `[x, y, z, rx, ry, rz]` with the orientation as a rotation vector (axis times angle,
angle in [0, π]); quaternions here are (w, x, y, z). Three kinds of function, by how they are used:

- plain floats on tuples (`rotvec_to_quat`, `slerp`, `interpolate_rotvec`, `matrix3`, ...): for
  per-sample paths (the 100 Hz sync loop, the wrist-sensor mapping at 125-500 Hz), where numpy's
  per-call overhead on three numbers is ten times the arithmetic;
- one 3 × 3 numpy matrix (`rotvec_to_matrix`, `matrix_to_rotvec`): the simulator and the arm;
- rows (`*_rows`): many samples at once. Matrices, composition and rotating vectors go through
  SciPy's `Rotation` (several times faster than numpy expressions over (n, 3, 3)); the pairwise
  slerp of bracketing samples stays in numpy, where SciPy's composition-based equivalent measured
  about three times slower. SciPy is imported on first use, so the CLI's start-up never loads it.

Slerp picks the shorter arc; interpolated orientations come back in whichever of the two
equivalent rotation-vector forms (`r` and `r·(1 − 2π/|r|)`) lies closer to the first input, so a
controller that flips between them near π causes no spurious jumps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z), unit norm
Mat3 = tuple[Vec3, Vec3, Vec3]  # rows
F64 = npt.NDArray[np.float64]

# Below this angle (rad) series expansions replace sin(θ)/θ and its kin, avoiding 0/0.
_SMALL_ANGLE = 1e-6
# Above this quaternion dot product (half-angle < ~0.5 mrad) normalised lerp replaces slerp:
# its error (~angle³) is then below 1e-10 rad, and acos near 1 loses precision.
_NLERP_DOT = 0.9999999


# -- plain floats ----------------------------------------------------------------------------------
def rotvec_to_quat(r: Sequence[float]) -> Quat:
    """Unit quaternion (w, x, y, z) of a rotation vector."""
    x, y, z = r[0], r[1], r[2]
    angle = math.sqrt(x * x + y * y + z * z)
    # k = sin(θ/2)/θ, by its series near 0
    k = 0.5 - angle * angle / 48.0 if angle < _SMALL_ANGLE else math.sin(angle / 2.0) / angle
    return (math.cos(angle / 2.0), x * k, y * k, z * k)


def quat_to_rotvec(q: Sequence[float]) -> Vec3:
    """Rotation vector (angle in [0, π]) of a quaternion (need not be exactly unit)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:  # q and -q are the same rotation; pick the one with angle <= π
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(s, w)
    k = 2.0 / w if s < _SMALL_ANGLE else angle / s
    return (x * k, y * k, z * k)


def slerp(q0: Sequence[float], q1: Sequence[float], u: float) -> Quat:
    """Spherical linear interpolation along the shorter arc; unit result."""
    w0, x0, y0, z0 = q0[0], q0[1], q0[2], q0[3]
    w1, x1, y1, z1 = q1[0], q1[1], q1[2], q1[3]
    dot = w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1
    if dot < 0.0:
        w1, x1, y1, z1, dot = -w1, -x1, -y1, -z1, -dot
    if dot > _NLERP_DOT:
        k0, k1 = 1.0 - u, u
    else:
        theta = math.acos(min(1.0, dot))
        sin_theta = math.sin(theta)
        k0 = math.sin((1.0 - u) * theta) / sin_theta
        k1 = math.sin(u * theta) / sin_theta
    w, x, y, z = k0 * w0 + k1 * w1, k0 * x0 + k1 * x1, k0 * y0 + k1 * y1, k0 * z0 + k1 * z1
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


def closest_rotvec(r: Vec3, near: Sequence[float]) -> Vec3:
    """`r` or its equivalent form `r·(1 − 2π/|r|)`, whichever is closer to `near`."""
    angle = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if angle < _SMALL_ANGLE:
        return r
    k = 1.0 - 2.0 * math.pi / angle
    alt = (r[0] * k, r[1] * k, r[2] * k)
    d_r = sum((a - b) ** 2 for a, b in zip(r, near[:3], strict=True))
    d_alt = sum((a - b) ** 2 for a, b in zip(alt, near[:3], strict=True))
    return alt if d_alt < d_r else r


def interpolate_rotvec(r0: Sequence[float], r1: Sequence[float], u: float) -> Vec3:
    """The orientation a fraction `u` of the way from `r0` to `r1` (slerp), in `r0`'s form."""
    if u <= 0.0:
        return (r0[0], r0[1], r0[2])
    q = slerp(rotvec_to_quat(r0), rotvec_to_quat(r1), u)
    return closest_rotvec(quat_to_rotvec(q), r0)


def matrix3(rotvec: Sequence[float] | F64) -> Mat3:
    """Rodrigues: the rotation matrix (rows of plain floats) of a rotation vector [rad]."""
    x, y, z = float(rotvec[0]), float(rotvec[1]), float(rotvec[2])
    theta2 = x * x + y * y + z * z
    # R = I + a [r]x + b [r]x², with a = sin θ / θ and b = (1 − cos θ) / θ² (series near 0)
    if theta2 < _SMALL_ANGLE * _SMALL_ANGLE:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    return (
        (1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y),
        (b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x),
        (b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)),
    )


def apply3(m: Mat3, v: Sequence[float]) -> Vec3:
    """m @ v."""
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def apply3_transposed(m: Mat3, v: Sequence[float]) -> Vec3:
    """mᵀ @ v (the inverse rotation)."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


def compose3(a: Mat3, b: Mat3) -> Mat3:
    """a @ b (rotate by b, then by a)."""
    return (apply3_transposed(b, a[0]), apply3_transposed(b, a[1]), apply3_transposed(b, a[2]))


# -- one numpy matrix --------------------------------------------------------------------------------
def rotvec_to_matrix(rotvec: Sequence[float] | F64) -> F64:
    """The 3 × 3 rotation matrix of a rotation vector (the first three values) [rad]."""
    return np.array(matrix3(rotvec), dtype=np.float64)


def matrix_to_rotvec(rot: F64) -> F64:
    """The rotation vector of a rotation matrix, angle in [0, π]."""
    r = rot.tolist()
    ax, ay, az = r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]
    # atan2 of sine and cosine keeps the angle exact near 0 and π, where acos alone loses half the digits
    sin_angle = math.sqrt(ax * ax + ay * ay + az * az) / 2.0
    angle = math.atan2(sin_angle, (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0)
    if angle < 1e-9:
        return np.array([ax / 2.0, ay / 2.0, az / 2.0])
    if math.pi - angle < 1e-4:
        # Near π the antisymmetric part vanishes: the axis comes from the symmetric part
        # (R + Rᵀ)/2 − cos θ·I = (1 − cos θ) k kᵀ, its sign from what is left of the antisymmetric part.
        c = math.cos(angle)
        col = max(range(3), key=lambda i: r[i][i])
        axis = [(r[i][col] + r[col][i]) / 2.0 - (c if i == col else 0.0) for i in range(3)]
        norm = math.sqrt(sum(x * x for x in axis))
        sign = -1.0 if axis[0] * ax + axis[1] * ay + axis[2] * az < 0.0 else 1.0
        return np.array([sign * x / norm * angle for x in axis])
    scale = angle / (2.0 * math.sin(angle))
    return np.array([ax * scale, ay * scale, az * scale])


def pose_to_matrix(pose: Sequence[float] | F64) -> tuple[F64, F64]:
    """Split a UR pose [x, y, z, rx, ry, rz] into position and rotation matrix."""
    return np.asarray(pose[:3], dtype=float).copy(), rotvec_to_matrix(pose[3:6])


def matrix_to_pose(position: F64, rot: F64) -> F64:
    """A UR pose [x, y, z, rx, ry, rz] from a position and a rotation matrix."""
    return np.concatenate([position, matrix_to_rotvec(rot)])


def integrate_rotation(rot: F64, omega: Sequence[float] | F64, dt_s: float) -> F64:
    """Rotate by the base-frame angular velocity omega for dt (exact for constant omega)."""
    w = np.asarray(omega, dtype=np.float64) * dt_s
    result: F64 = rotvec_to_matrix(w) @ rot
    return result


def rotation_error(current: F64, target: F64) -> F64:
    """The base-frame rotation vector that takes `current` to `target`."""
    return matrix_to_rotvec(target @ current.T)


# -- rows --------------------------------------------------------------------------------------------
def _rotation() -> Any:
    from scipy.spatial.transform import Rotation  # imported on first use: scipy is slow to load

    return Rotation


def rotvec_to_matrix_rows(rotvec: F64) -> F64:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3)."""
    r = np.asarray(rotvec, dtype=np.float64)
    flat = r.reshape(-1, 3)
    out: F64 = _rotation().from_rotvec(flat).as_matrix().reshape((*r.shape[:-1], 3, 3))
    return out


def matrix_to_rotvec_rows(rot: F64) -> F64:
    """Rotation vectors (..., 3), angle in [0, π], of rotation matrices (..., 3, 3)."""
    m = np.asarray(rot, dtype=np.float64)
    out: F64 = _rotation().from_matrix(m.reshape(-1, 3, 3)).as_rotvec().reshape((*m.shape[:-2], 3))
    return out


def rotate_rows(rotvec: F64, vectors: F64, *, inverse: bool = False) -> F64:
    """R(rotvec) @ v per row (Rᵀ @ v with `inverse`); leading dimensions broadcast."""
    m = rotvec_to_matrix_rows(rotvec)
    v = np.asarray(vectors, dtype=np.float64)[..., :, None]
    out: F64 = ((np.swapaxes(m, -1, -2) if inverse else m) @ v)[..., 0]
    return out


def compose_rows(a: F64, b: F64) -> F64:
    """Rotation vectors of R(a) @ R(b) per row (rotate by b, then by a), angle in [0, π]."""
    rotation = _rotation()
    out: F64 = (rotation.from_rotvec(np.atleast_2d(a)) * rotation.from_rotvec(np.atleast_2d(b))).as_rotvec()
    return out


def rotvec_to_quat_rows(r: F64) -> F64:
    """Row-wise `rotvec_to_quat`: (n, 4) unit quaternions (w, x, y, z)."""
    angle = np.sqrt(np.sum(r * r, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(angle < _SMALL_ANGLE, 0.5 - angle * angle / 48.0, np.sin(angle / 2.0) / angle)
    return np.column_stack((np.cos(angle / 2.0), r * k[:, None]))


def quat_to_rotvec_rows(q: F64) -> F64:
    """Row-wise `quat_to_rotvec` of (n, 4) quaternions (w, x, y, z), not necessarily unit."""
    q = np.where((q[:, 0] < 0.0)[:, None], -q, q)
    w, v = q[:, 0], q[:, 1:]
    s = np.sqrt(np.sum(v * v, axis=1))
    angle = 2.0 * np.arctan2(s, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(s < _SMALL_ANGLE, 2.0 / w, angle / s)
    out: F64 = v * k[:, None]
    return out


def slerp_rows(q0: F64, q1: F64, u: F64) -> F64:
    """Row-wise `slerp` of (n, 4) quaternion pairs at fractions u (n,)."""
    dot = np.sum(q0 * q1, axis=1)
    flip = dot < 0.0
    q1 = np.where(flip[:, None], -q1, q1)
    dot = np.where(flip, -dot, dot)
    theta = np.arccos(np.minimum(1.0, dot))
    sin_theta = np.sin(theta)
    near = dot > _NLERP_DOT
    with np.errstate(divide="ignore", invalid="ignore"):
        k0 = np.where(near, 1.0 - u, np.sin((1.0 - u) * theta) / sin_theta)
        k1 = np.where(near, u, np.sin(u * theta) / sin_theta)
    q = k0[:, None] * q0 + k1[:, None] * q1
    out: F64 = q / np.sqrt(np.sum(q * q, axis=1))[:, None]
    return out


def closest_rotvec_rows(r: F64, near: F64) -> F64:
    """Row-wise `closest_rotvec`."""
    angle = np.sqrt(np.sum(r * r, axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        alt = r * (1.0 - 2.0 * math.pi / angle)[:, None]
    d_r = np.sum((r - near) ** 2, axis=1)
    d_alt = np.sum((alt - near) ** 2, axis=1)
    use_alt = (angle >= _SMALL_ANGLE) & (d_alt < d_r)
    out: F64 = np.where(use_alt[:, None], alt, r)
    return out


def interpolate_rotvec_rows(r0: F64, r1: F64, u: F64) -> F64:
    """Row-wise `interpolate_rotvec`: (n, 3) orientations a fraction u (n,) from r0 to r1."""
    q = slerp_rows(rotvec_to_quat_rows(r0), rotvec_to_quat_rows(r1), u)
    r = closest_rotvec_rows(quat_to_rotvec_rows(q), r0)
    out: F64 = np.where((u <= 0.0)[:, None], r0, r)
    return out


def interpolate_rotvec_series(t_src: npt.NDArray[np.int64], rotvecs: F64, t: npt.NDArray[np.int64]) -> F64:
    """Orientations at times `t` of a time series (t_src sorted), by slerp between the bracketing
    samples; held at the first and last sample outside the series."""
    n = t_src.size
    hi = np.clip(np.searchsorted(t_src, t, side="right"), 1, max(n - 1, 1))
    lo = hi - 1 if n > 1 else np.zeros_like(hi)
    hi = hi if n > 1 else lo
    span = (t_src[hi] - t_src[lo]).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(span > 0, (t - t_src[lo]) / span, 0.0)
    return interpolate_rotvec_rows(rotvecs[lo], rotvecs[hi], np.clip(u, 0.0, 1.0))
