"""Pure interpolation of robot state, on arrays: vectors linearly, rotation-vector orientations by slerp.

UR poses are `[x, y, z, rx, ry, rz]` with the orientation as a rotation vector (axis times angle,
angle in [0, π]). Interpolating the rotation vector component-wise is wrong near π, where the
controller may flip between `r` and the equivalent `r·(1 − 2π/|r|)`; so orientations go through
unit quaternions and spherical linear interpolation, and the result is returned in whichever of
the two equivalent rotation-vector forms lies closer to the first input (no spurious flips).

Every function works on rows: `(n, 3)` rotation vectors, `(n, 4)` quaternions `(w, x, y, z)`,
`(n, 6)` poses and one fraction per row; a live tick passes one or two rows, a replay tick ~100.
Norms are written out per component: on a few rows numpy's reductions cost more than the maths.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Vec3 = tuple[float, float, float]
Vector6 = tuple[float, float, float, float, float, float]
FloatRows = npt.NDArray[np.float64]  # (n, k)
FloatColumn = npt.NDArray[np.float64]  # (n,)

# Below this angle (rad) the series expansions replace sin(θ)/θ, avoiding 0/0.
_SMALL_ANGLE = 1e-6
# Above this quaternion dot product (half-angle < ~0.5 mrad) normalised lerp replaces slerp:
# its error (~angle³) is then below 1e-10 rad, and acos near 1 loses precision.
_NLERP_DOT = 0.9999999


def fractions(t0_ns: npt.NDArray[np.int64], t1_ns: npt.NDArray[np.int64], t_ns: npt.NDArray[np.int64]) -> FloatColumn:
    """Where each `t_ns` lies between `t0_ns` and `t1_ns`, clamped to [0, 1] (0 where they coincide)."""
    span = (t1_ns - t0_ns).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        u: FloatColumn = np.where(span > 0, np.clip((t_ns - t0_ns) / span, 0.0, 1.0), 0.0)
    return u


def lerp(a: FloatRows, b: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise linear interpolation: row i is `a[i]` at u[i] = 0 and `b[i]` at u[i] = 1."""
    if a.shape != b.shape:
        raise ValueError(f"cannot interpolate arrays of shapes {a.shape} and {b.shape}")
    out: FloatRows = a + (b - a) * u[:, None]
    return out


def _norms(v: FloatRows) -> FloatColumn:
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    out: FloatColumn = np.sqrt(x * x + y * y + z * z)
    return out


def rotvecs_to_quats(r: FloatRows) -> FloatRows:
    """Unit quaternions (w, x, y, z) of rotation vectors."""
    angle = _norms(r)
    with np.errstate(divide="ignore", invalid="ignore"):
        # k = sin(θ/2)/θ, by its series near 0
        k = np.where(angle < _SMALL_ANGLE, 0.5 - angle * angle / 48.0, np.sin(angle / 2.0) / angle)
    out = np.empty((r.shape[0], 4))
    out[:, 0] = np.cos(angle / 2.0)
    out[:, 1:] = r * k[:, None]
    return out


def quats_to_rotvecs(q: FloatRows) -> FloatRows:
    """Rotation vectors (angle in [0, π]) of quaternions (need not be exactly unit)."""
    q = np.where(q[:, :1] < 0.0, -q, q)  # q and -q are the same rotation; pick the one with angle <= π
    w, v = q[:, 0], q[:, 1:]
    s = _norms(v)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(s < _SMALL_ANGLE, 2.0 / w, 2.0 * np.arctan2(s, w) / s)
    out: FloatRows = v * k[:, None]
    return out


def quat_to_rotvec(q: tuple[float, float, float, float]) -> Vec3:
    """`quats_to_rotvecs` of one quaternion, as floats (for per-message decoders)."""
    x, y, z = quats_to_rotvecs(np.array([q], dtype=np.float64))[0].tolist()
    return (x, y, z)


def slerp(q0: FloatRows, q1: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise spherical linear interpolation along the shorter arc; unit results."""
    dot = np.einsum("ij,ij->i", q0, q1)
    flip = dot < 0.0
    q1 = np.where(flip[:, None], -q1, q1)
    dot = np.abs(dot)
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.arccos(np.minimum(1.0, dot))
        sin_theta = np.sin(theta)
        near = dot > _NLERP_DOT
        k0 = np.where(near, 1.0 - u, np.sin((1.0 - u) * theta) / sin_theta)
        k1 = np.where(near, u, np.sin(u * theta) / sin_theta)
    q = k0[:, None] * q0 + k1[:, None] * q1
    out: FloatRows = q / np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    return out


def closest_rotvecs(r: FloatRows, near: FloatRows) -> FloatRows:
    """Each `r` or its equivalent form `r·(1 − 2π/|r|)`, whichever is closer to `near`."""
    angle = _norms(r)
    with np.errstate(divide="ignore", invalid="ignore"):
        alt = r * (1.0 - 2.0 * math.pi / angle)[:, None]
    d_r, d_alt = r - near, alt - near
    use_alt = (angle >= _SMALL_ANGLE) & (np.einsum("ij,ij->i", d_alt, d_alt) < np.einsum("ij,ij->i", d_r, d_r))
    out: FloatRows = np.where(use_alt[:, None], alt, r)
    return out


def interpolate_rotvecs(r0: FloatRows, r1: FloatRows, u: FloatColumn) -> FloatRows:
    """The orientations a fraction `u` of the way from `r0` to `r1` (slerp), in `r0`'s form."""
    q = slerp(rotvecs_to_quats(r0), rotvecs_to_quats(r1), u)
    r = closest_rotvecs(quats_to_rotvecs(q), r0)
    out: FloatRows = np.where((u <= 0.0)[:, None], r0, r)
    return out


def interpolate_poses(p0: FloatRows, p1: FloatRows, u: FloatColumn) -> FloatRows:
    """UR poses `[x, y, z, rx, ry, rz]` between rows of `p0` and `p1`: position lerp, orientation slerp."""
    if p0.shape[-1:] != (6,) or p1.shape != p0.shape:
        raise ValueError(f"poses are (n, 6) arrays, got shapes {p0.shape} and {p1.shape}")
    out = np.empty_like(p0)
    out[:, :3] = lerp(p0[:, :3], p1[:, :3], u)
    out[:, 3:] = interpolate_rotvecs(p0[:, 3:], p1[:, 3:], u)
    return out
