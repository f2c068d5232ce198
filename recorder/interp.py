"""Pure interpolation of robot state, on arrays: vectors linearly, rotation-vector orientations by slerp.

UR poses are `[x, y, z, rx, ry, rz]` with the orientation as a rotation vector (axis times angle,
angle in [0, π]). Interpolating the rotation vector component-wise is wrong near π, where the
controller may flip between `r` and the equivalent `r·(1 − 2π/|r|)`; so orientations go through
unit quaternions and spherical linear interpolation, and the result is returned in whichever of
the two equivalent rotation-vector forms lies closer to the first input (no spurious flips).

Every function works on rows: `(n, 3)` rotation vectors, `(n, 4)` quaternions `(w, x, y, z)`,
`(n, 6)` poses and one fraction per row; a live tick passes one or two rows, a replay tick ~100.
On so few rows numpy's fixed cost per call dominates: the maths is written to make few calls
(both ends converted at once, no normalising where the result does not depend on the norm).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Vec3 = tuple[float, float, float]
Vector6 = tuple[float, float, float, float, float, float]
FloatRows = npt.NDArray[np.float64]  # (n, k)
FloatColumn = npt.NDArray[np.float64]  # (n,)

# Below this angle (rad) a rotation vector has no second form worth choosing.
_SMALL_ANGLE = 1e-6
# Divisors are at least this: sin(θ)/θ and θ/sin(θ) stay accurate for tiny θ, and 0/0 becomes 0.
_TINY = 1e-300
# Above this quaternion dot product (half-angle < ~0.5 mrad) normalised lerp replaces slerp:
# its error (~angle³) is then below 1e-10 rad, and acos near 1 loses precision.
_NLERP_DOT = 0.9999999


def lerp(a: FloatRows, b: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise linear interpolation: row i is `a[i]` at u[i] = 0 and `b[i]` at u[i] = 1."""
    if a.shape != b.shape:
        raise ValueError(f"cannot interpolate arrays of shapes {a.shape} and {b.shape}")
    out: FloatRows = a + (b - a) * u[:, None]
    return out


def _norms(v: FloatRows) -> FloatColumn:
    out: FloatColumn = np.sqrt(np.einsum("ij,ij->i", v, v))
    return out


def _quats(r: FloatRows) -> tuple[FloatColumn, FloatRows]:
    """(w, xyz) of the unit quaternions of rotation vectors."""
    angle = _norms(r)
    half = angle * 0.5
    # xyz = r·sin(θ/2)/θ, accurate down to tiny angles; θ = 0 gives 0/tiny = 0, as it should
    k = np.sin(half) / np.maximum(angle, _TINY)
    return np.cos(half), r * k[:, None]


def _rotvecs(w: FloatColumn, xyz: FloatRows) -> tuple[FloatRows, FloatColumn]:
    """Rotation vectors (angle in [0, π]) of quaternions of any norm, and their angles."""
    s = _norms(xyz)
    aw = np.abs(w)  # q and -q are the same rotation: the one with w >= 0 has angle <= π
    angle = 2.0 * np.arctan2(s, aw)
    # r = xyz·θ/|xyz| (scale-free), accurate down to tiny angles; |xyz| = 0 gives 0/tiny = 0
    k = angle / np.maximum(s, _TINY)
    out: FloatRows = xyz * np.copysign(k, w)[:, None]
    return out, angle


def rotvecs_to_quats(r: FloatRows) -> FloatRows:
    """Unit quaternions (w, x, y, z) of rotation vectors."""
    w, xyz = _quats(r)
    out: FloatRows = np.column_stack((w, xyz))
    return out


def quats_to_rotvecs(q: FloatRows) -> FloatRows:
    """Rotation vectors (angle in [0, π]) of quaternions (need not be exactly unit)."""
    return _rotvecs(q[:, 0], q[:, 1:])[0]


def quat_to_rotvec(q: tuple[float, float, float, float]) -> Vec3:
    """`quats_to_rotvecs` of one quaternion, as floats (for per-message decoders)."""
    x, y, z = quats_to_rotvecs(np.array([q], dtype=np.float64))[0].tolist()
    return (x, y, z)


def _slerp_weights(dot: FloatColumn, u: FloatColumn) -> tuple[FloatColumn, FloatColumn]:
    """Slerp's weights of q0 and q1 along the shorter arc, from their dot product."""
    c = np.abs(dot)  # -q1 is the same rotation: the shorter arc is to whichever of the two is nearer
    theta = np.arccos(np.minimum(1.0, c))
    sin_theta = np.sin(theta)
    far = c <= _NLERP_DOT
    v = 1.0 - u
    k0 = np.divide(np.sin(v * theta), sin_theta, out=v, where=far)  # v is not needed after
    k1 = np.divide(np.sin(u * theta), sin_theta, out=u.copy(), where=far)
    return k0, np.copysign(k1, dot)  # k1 >= 0: its sign says which of q1 and -q1


def _closest(r: FloatRows, angle: FloatColumn, near: FloatRows) -> FloatRows:
    """`closest_rotvecs` of rotation vectors whose angles are known."""
    # alt = r·c with c = 1 − 2π/|r| lies on r's line: it is the closer one iff |r|(|r| − π) > r·near
    use_alt = (angle >= _SMALL_ANGLE) & (angle * (angle - math.pi) > np.einsum("ij,ij->i", r, near))
    if not use_alt.any():
        return r
    c = 1.0 - np.divide(2.0 * math.pi, angle, out=np.zeros_like(angle), where=use_alt)
    out: FloatRows = r * c[:, None]
    return out


def closest_rotvecs(r: FloatRows, near: FloatRows) -> FloatRows:
    """Each `r` or its equivalent form `r·(1 − 2π/|r|)`, whichever is closer to `near`."""
    return _closest(r, _norms(r), near)


def interpolate_rotvecs(r0: FloatRows, r1: FloatRows, u: FloatColumn) -> FloatRows:
    """The orientations a fraction `u` of the way from `r0` to `r1` (slerp), in `r0`'s form."""
    n = r0.shape[0]
    w, xyz = _quats(np.concatenate((r0, r1)))  # both ends at once: half the calls on a few rows
    w0, w1, xyz0, xyz1 = w[:n], w[n:], xyz[:n], xyz[n:]
    k0, k1 = _slerp_weights(w0 * w1 + np.einsum("ij,ij->i", xyz0, xyz1), u)
    # the rotation vector of the weighted sum does not depend on its norm: no normalising
    r, angle = _rotvecs(k0 * w0 + k1 * w1, k0[:, None] * xyz0 + k1[:, None] * xyz1)
    out = _closest(r, angle, r0)
    at_start = u <= 0.0
    if at_start.any():
        out = np.where(at_start[:, None], r0, out)
    return out


def interpolate_poses(p0: FloatRows, p1: FloatRows, u: FloatColumn) -> FloatRows:
    """UR poses `[x, y, z, rx, ry, rz]` between rows of `p0` and `p1`: position lerp, orientation slerp."""
    if p0.shape[-1:] != (6,) or p1.shape != p0.shape:
        raise ValueError(f"poses are (n, 6) arrays, got shapes {p0.shape} and {p1.shape}")
    out = np.empty_like(p0)
    out[:, :3] = lerp(p0[:, :3], p1[:, :3], u)
    out[:, 3:] = interpolate_rotvecs(p0[:, 3:], p1[:, 3:], u)
    return out
