"""Rigid-body kinematics, vectorised over rows: rotation vectors, the fingertip-frame twist.

Frames: `base` is the robot base, `tcp` the tool centre point (UR `actual_TCP_pose`: x y z and a
rotation vector rx ry rz, base frame), `sensor` the fingertip frame whose z axis is the outward
normal of the taxel array (RigInfo.sensor_to_tcp is its pose in the TCP frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

# Below this angle the Rodrigues coefficients use their Taylor series (no 0/0).
_SMALL_ANGLE_RAD = 1e-6


def skew(v: F64) -> F64:
    """The (..., 3, 3) cross-product matrices of (..., 3) vectors."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    rows = (
        np.stack([zero, -z, y], axis=-1),
        np.stack([z, zero, -x], axis=-1),
        np.stack([-y, x, zero], axis=-1),
    )
    return np.stack(rows, axis=-2)


def _coefficients(rotvec: F64) -> tuple[F64, F64, F64]:
    """alpha, a, b with R = alpha I + a [r]x + b r r^T (Rodrigues with an unnormalised axis)."""
    theta2 = np.einsum("...i,...i->...", rotvec, rotvec)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE_RAD
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    return 1.0 - b * theta2, a, b


def rotvec_to_matrix(rotvec: F64) -> F64:
    """Rotation matrices (..., 3, 3) from rotation vectors (..., 3) by Rodrigues' formula."""
    r = np.asarray(rotvec, dtype=np.float64)
    alpha, a, b = _coefficients(r)
    eye = np.broadcast_to(np.eye(3), (*r.shape[:-1], 3, 3))
    out: F64 = (
        alpha[..., None, None] * eye
        + a[..., None, None] * skew(r)
        + b[..., None, None] * (r[..., :, None] * r[..., None, :])
    )
    return out


def rotate(rotvec: F64, vectors: F64, *, inverse: bool = False) -> F64:
    """R(rotvec) @ v per row (or R^T @ v with inverse), without forming matrices."""
    r = np.asarray(rotvec, dtype=np.float64)
    alpha, a, b = _coefficients(r)
    sign = -1.0 if inverse else 1.0
    dot = np.einsum("...i,...i->...", r, vectors)
    out: F64 = (
        alpha[..., None] * vectors + (sign * a)[..., None] * np.cross(r, vectors) + (b * dot)[..., None] * r
    )
    return out


@dataclass(frozen=True)
class SensorKinematics:
    """Per-row fingertip-frame quantities."""

    velocity_mps: F64  # (n, 3) velocity of the sensor origin, sensor frame
    omega_radps: F64  # (n, 3) angular velocity, sensor frame
    force_n: F64  # (n, 3) force, sensor frame

    @property
    def tangential_speed_mps(self) -> F64:
        """Speed in the sensor plane: sqrt(vx^2 + vy^2)."""
        out: F64 = np.hypot(self.velocity_mps[:, 0], self.velocity_mps[:, 1])
        return out


def sensor_kinematics(
    tcp_pose: F64, tcp_speed: F64, tcp_force: F64, sensor_to_tcp: tuple[float, ...]
) -> SensorKinematics:
    """The TCP twist and force (base frame) expressed in the sensor frame.

    The sensor origin moves with v_tcp + w x r, r = R_base_tcp @ t_tcp_sensor (the lever arm); the
    force is taken as expressed in the base frame, like UR's actual_TCP_force.
    """
    tcp_rotvec = tcp_pose[:, 3:6]
    offset = np.asarray(sensor_to_tcp, dtype=np.float64)
    # R_base_sensor = R_base_tcp @ R_tcp_sensor, so x_sensor = R_tcp_sensor^T @ (R_base_tcp^T @ x).
    r_tcp_sensor = rotvec_to_matrix(offset[3:6])
    omega_base = tcp_speed[:, 3:6]
    v_base = tcp_speed[:, 0:3]
    if np.any(offset[0:3]):
        lever_base = rotate(tcp_rotvec, np.broadcast_to(offset[0:3], omega_base.shape))
        v_base = v_base + np.cross(omega_base, lever_base)
    # One Rodrigues pass over the three vectors of every row.
    stacked = np.stack([v_base, omega_base, tcp_force[:, 0:3]], axis=1)
    sensor = rotate(tcp_rotvec[:, None, :], stacked, inverse=True) @ r_tcp_sensor
    return SensorKinematics(velocity_mps=sensor[:, 0], omega_radps=sensor[:, 1], force_n=sensor[:, 2])
