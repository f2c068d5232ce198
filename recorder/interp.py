"""Pure interpolation of robot state: vectors linearly, rotation-vector orientations by slerp.

UR poses are `[x, y, z, rx, ry, rz]` with the orientation as a rotation vector (axis times angle,
angle in [0, π]). Interpolating the rotation vector component-wise is wrong near π, where the
controller may flip between `r` and the equivalent `r·(1 − 2π/|r|)`; so orientations go through
unit quaternions and spherical linear interpolation, and the result is returned in whichever of
the two equivalent rotation-vector forms lies closer to the first input (no spurious flips).
Pure Python on 3- and 6-tuples: for six numbers per sample this is faster than numpy; the `_rows`
functions do the same maths on arrays of many samples at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z), unit norm
Vector6 = tuple[float, float, float, float, float, float]
FloatRows = npt.NDArray[np.float64]  # (n, k)
FloatColumn = npt.NDArray[np.float64]  # (n,)

# Below this angle (rad) the series expansions replace sin(θ)/θ, avoiding 0/0.
_SMALL_ANGLE = 1e-6
# Above this quaternion dot product (half-angle < ~0.5 mrad) normalised lerp replaces slerp:
# its error (~angle³) is then below 1e-10 rad, and acos near 1 loses precision.
_NLERP_DOT = 0.9999999


def fraction(t0_ns: int, t1_ns: int, t_ns: int) -> float:
    """Where `t_ns` lies between `t0_ns` and `t1_ns`, clamped to [0, 1] (0 when they coincide)."""
    span = t1_ns - t0_ns
    if span <= 0:
        return 0.0
    return min(1.0, max(0.0, (t_ns - t0_ns) / span))


def lerp(a: Sequence[float], b: Sequence[float], u: float) -> tuple[float, ...]:
    """Component-wise linear interpolation, `a` at u = 0 and `b` at u = 1."""
    if len(a) != len(b):
        raise ValueError(f"cannot interpolate vectors of lengths {len(a)} and {len(b)}")
    return tuple(x + (y - x) * u for x, y in zip(a, b, strict=True))


def lerp6(a: Sequence[float], b: Sequence[float], u: float) -> Vector6:
    """`lerp` of two 6-vectors (twist, wrench)."""
    r = lerp(a, b, u)
    if len(r) != 6:
        raise ValueError(f"expected 6-vectors, got length {len(r)}")
    return (r[0], r[1], r[2], r[3], r[4], r[5])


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


def interpolate_pose(p0: Sequence[float], p1: Sequence[float], u: float) -> Vector6:
    """A UR pose `[x, y, z, rx, ry, rz]` between `p0` and `p1`: position lerp, orientation slerp."""
    if len(p0) != 6 or len(p1) != 6:
        raise ValueError(f"poses are 6-vectors, got lengths {len(p0)} and {len(p1)}")
    x, y, z = (p0[i] + (p1[i] - p0[i]) * u for i in range(3))
    rx, ry, rz = interpolate_rotvec(p0[3:], p1[3:], u)
    return (x, y, z, rx, ry, rz)


# -- many at once: the same maths on (n, 6) arrays (a replay resolves ~50 frames per tick) -------
def lerp_rows(a: FloatRows, b: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise `lerp`: row i is `a[i]` at u[i] = 0 and `b[i]` at u[i] = 1."""
    out: FloatRows = a + (b - a) * u[:, None]
    return out


def interpolate_poses(p0: FloatRows, p1: FloatRows, u: FloatColumn) -> FloatRows:
    """Row-wise `interpolate_pose` (tested equal to it)."""
    out = np.empty_like(p0)
    out[:, :3] = lerp_rows(p0[:, :3], p1[:, :3], u)
    r0 = p0[:, 3:]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = _slerp_rows(_rotvec_to_quat_rows(r0), _rotvec_to_quat_rows(p1[:, 3:]), u)
        r = _closest_rotvec_rows(_quat_to_rotvec_rows(q), r0)
    out[:, 3:] = np.where((u <= 0.0)[:, None], r0, r)
    return out


def _rotvec_to_quat_rows(r: FloatRows) -> FloatRows:
    angle = np.sqrt(np.sum(r * r, axis=1))
    k = np.where(angle < _SMALL_ANGLE, 0.5 - angle * angle / 48.0, np.sin(angle / 2.0) / angle)
    return np.column_stack((np.cos(angle / 2.0), r * k[:, None]))


def _quat_to_rotvec_rows(q: FloatRows) -> FloatRows:
    q = np.where((q[:, 0] < 0.0)[:, None], -q, q)
    w, v = q[:, 0], q[:, 1:]
    s = np.sqrt(np.sum(v * v, axis=1))
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s < _SMALL_ANGLE, 2.0 / w, angle / s)
    out: FloatRows = v * k[:, None]
    return out


def _slerp_rows(q0: FloatRows, q1: FloatRows, u: FloatColumn) -> FloatRows:
    dot = np.sum(q0 * q1, axis=1)
    flip = dot < 0.0
    q1 = np.where(flip[:, None], -q1, q1)
    dot = np.where(flip, -dot, dot)
    theta = np.arccos(np.minimum(1.0, dot))
    sin_theta = np.sin(theta)
    near = dot > _NLERP_DOT
    k0 = np.where(near, 1.0 - u, np.sin((1.0 - u) * theta) / sin_theta)
    k1 = np.where(near, u, np.sin(u * theta) / sin_theta)
    q = k0[:, None] * q0 + k1[:, None] * q1
    out: FloatRows = q / np.sqrt(np.sum(q * q, axis=1))[:, None]
    return out


def _closest_rotvec_rows(r: FloatRows, near: FloatRows) -> FloatRows:
    angle = np.sqrt(np.sum(r * r, axis=1))
    alt = r * (1.0 - 2.0 * math.pi / angle)[:, None]
    d_r = np.sum((r - near) ** 2, axis=1)
    d_alt = np.sum((alt - near) ** 2, axis=1)
    use_alt = (angle >= _SMALL_ANGLE) & (d_alt < d_r)
    out: FloatRows = np.where(use_alt[:, None], alt, r)
    return out
