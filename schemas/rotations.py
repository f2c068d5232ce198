"""Rotations, said once: rotation vectors (UR's axis·angle) ↔ matrices and quaternions, slerp, composition.

UR poses are `[x, y, z, rx, ry, rz]` with the orientation as a rotation vector (axis times angle,
angle in [0, π]); quaternions here are (w, x, y, z). Three kinds of function, by how they are used:

- plain floats on tuples (`rotvec_to_quat`, `slerp`, `interpolate_rotvec`, `matrix3`, ...): for
  per-sample paths (the 100 Hz sync loop, the wrist-sensor mapping at 125-500 Hz), where numpy's
  per-call overhead on three numbers is ten times the arithmetic;
- one 3 × 3 numpy matrix (`rotvec_to_matrix`, `matrix_to_rotvec`): the simulator and the arm;
- rows (`*_rows`): many samples at once. Matrices of rotation vectors (and so rotating vectors)
  are Rodrigues' formula in numpy: about half as fast as SciPy's `Rotation` per call (5 against
  3 ms for 30 000 rows), but importing `scipy.spatial` takes 0.4-1 s, a third of exporting an
  hour of trials, which needs nothing else from it. Matrices back to rotation vectors and
  composition go through `Rotation`; the pairwise slerp of bracketing samples stays in numpy,
  where SciPy's composition-based equivalent measured about three times slower. SciPy is
  imported on first use, so the CLI's start-up never loads it.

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


def _writable(a: F64) -> F64:
    """`a`, or a copy of it when it is read-only: scipy's compiled Rotation takes a writable buffer
    (a one-row column of a polars frame, zero-copy, is not)."""
    return a if a.flags.writeable else a.copy()


def rotvec_to_matrix_rows(rotvec: F64) -> F64:
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3): R = cos θ I + a [r]x + b r rᵀ."""
    r = np.asarray(rotvec, dtype=np.float64)
    theta = np.sqrt(np.einsum("...i,...i->...", r, r))
    small = theta < 1e-6  # the series' next terms are below 1e-24
    safe = np.where(small, 1.0, theta)
    half = np.sin(0.5 * safe)
    c = np.where(small, 1.0 - theta * theta / 2.0, np.cos(safe))
    a = np.where(small, 1.0 - theta * theta / 6.0, np.sin(safe) / safe)  # sin θ / θ
    b = np.where(small, 0.5 - theta * theta / 24.0, 2.0 * half * half / (safe * safe))  # (1 - cos θ) / θ²
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    bx, by, bz = b * x, b * y, b * z
    out: F64 = np.empty((*r.shape[:-1], 3, 3))
    out[..., 0, 0] = c + bx * x
    out[..., 0, 1] = bx * y - a * z
    out[..., 0, 2] = bx * z + a * y
    out[..., 1, 0] = by * x + a * z
    out[..., 1, 1] = c + by * y
    out[..., 1, 2] = by * z - a * x
    out[..., 2, 0] = bz * x - a * y
    out[..., 2, 1] = bz * y + a * x
    out[..., 2, 2] = c + bz * z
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
    ra, rb = (rotation.from_rotvec(_writable(np.atleast_2d(np.asarray(v, dtype=np.float64)))) for v in (a, b))
    out: F64 = (ra * rb).as_rotvec()
    return out


# The pairwise row maths below runs in the live sync loop on one or two rows per tick, where
# numpy's fixed cost per call dominates: it is written to make few calls (both ends converted at
# once, no normalising where the result does not depend on the norm).
_TINY = 1e-300  # divisors are at least this: sin(θ)/θ and θ/sin(θ) stay accurate, 0/0 becomes 0


def _norms(v: F64) -> F64:
    out: F64 = np.sqrt(np.einsum("ij,ij->i", v, v))
    return out


def _quats(r: F64) -> tuple[F64, F64]:
    """(w, xyz) of the unit quaternions of rotation vectors."""
    angle = _norms(r)
    half = angle * 0.5
    # xyz = r·sin(θ/2)/θ, accurate down to tiny angles; θ = 0 gives 0/tiny = 0, as it should
    k = np.sin(half) / np.maximum(angle, _TINY)
    return np.cos(half), r * k[:, None]


def _rotvecs(w: F64, xyz: F64) -> tuple[F64, F64]:
    """Rotation vectors (angle in [0, π]) of quaternions of any norm, and their angles."""
    s = _norms(xyz)
    aw = np.abs(w)  # q and -q are the same rotation: the one with w >= 0 has angle <= π
    angle = 2.0 * np.arctan2(s, aw)
    # r = xyz·θ/|xyz| (scale-free), accurate down to tiny angles; |xyz| = 0 gives 0/tiny = 0
    k = angle / np.maximum(s, _TINY)
    out: F64 = xyz * np.copysign(k, w)[:, None]
    return out, angle


def rotvec_to_quat_rows(r: F64) -> F64:
    """Row-wise `rotvec_to_quat`: (n, 4) unit quaternions (w, x, y, z)."""
    w, xyz = _quats(r)
    out: F64 = np.column_stack((w, xyz))
    return out


def quat_to_rotvec_rows(q: F64) -> F64:
    """Row-wise `quat_to_rotvec` of (n, 4) quaternions (w, x, y, z), not necessarily unit."""
    return _rotvecs(q[:, 0], q[:, 1:])[0]


def _slerp_weights(dot: F64, u: F64) -> tuple[F64, F64]:
    """Slerp's weights of q0 and q1 along the shorter arc, from their dot product."""
    c = np.abs(dot)  # -q1 is the same rotation: the shorter arc is to whichever of the two is nearer
    theta = np.arccos(np.minimum(1.0, c))
    sin_theta = np.sin(theta)
    far = c <= _NLERP_DOT
    v = 1.0 - u
    k0 = np.divide(np.sin(v * theta), sin_theta, out=v, where=far)  # v is not needed after
    k1 = np.divide(np.sin(u * theta), sin_theta, out=u.copy(), where=far)
    return k0, np.copysign(k1, dot)  # k1 >= 0: its sign says which of q1 and -q1


def _closest(r: F64, angle: F64, near: F64) -> F64:
    """`closest_rotvec_rows` of rotation vectors whose angles are known."""
    # alt = r·c with c = 1 − 2π/|r| lies on r's line: it is the closer one iff |r|(|r| − π) > r·near
    use_alt = (angle >= _SMALL_ANGLE) & (angle * (angle - math.pi) > np.einsum("ij,ij->i", r, near))
    if not np.count_nonzero(use_alt):
        return r
    c = 1.0 - np.divide(2.0 * math.pi, angle, out=np.zeros_like(angle), where=use_alt)
    out: F64 = r * c[:, None]
    return out


def closest_rotvec_rows(r: F64, near: F64) -> F64:
    """Row-wise `closest_rotvec`: each `r` or its equivalent form, whichever is closer to `near`."""
    return _closest(r, _norms(r), near)


def interpolate_rotvec_rows(r0: F64, r1: F64, u: F64) -> F64:
    """Row-wise `interpolate_rotvec`: (n, 3) orientations a fraction u (n,) from r0 to r1 by slerp,
    in r0's form."""
    n = r0.shape[0]
    w, xyz = _quats(np.concatenate((r0, r1)))  # both ends at once: half the calls on a few rows
    w0, w1, xyz0, xyz1 = w[:n], w[n:], xyz[:n], xyz[n:]
    k0, k1 = _slerp_weights(w0 * w1 + np.einsum("ij,ij->i", xyz0, xyz1), u)
    # the rotation vector of the weighted sum does not depend on its norm: no normalising
    r, angle = _rotvecs(k0 * w0 + k1 * w1, k0[:, None] * xyz0 + k1[:, None] * xyz1)
    out = _closest(r, angle, r0)
    at_start = u <= 0.0
    if np.count_nonzero(at_start):
        out = np.where(at_start[:, None], r0, out)
    return out


def interpolate_pose_rows(p0: F64, p1: F64, u: F64) -> F64:
    """UR poses `[x, y, z, rx, ry, rz]` between rows of `p0` and `p1`: position lerp, orientation slerp."""
    if p0.shape[-1:] != (6,) or p1.shape != p0.shape:
        raise ValueError(f"poses are (n, 6) arrays, got shapes {p0.shape} and {p1.shape}")
    out = np.empty_like(p0)
    out[:, :3] = p0[:, :3] + (p1[:, :3] - p0[:, :3]) * u[:, None]
    out[:, 3:] = interpolate_rotvec_rows(p0[:, 3:], p1[:, 3:], u)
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
