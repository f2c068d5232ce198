"""Rigid-body kinematics, vectorised over rows: the fingertip-frame twist (rotations: schemas.rotations).

Frames: `base` is the robot base, `tcp` the tool centre point (UR `actual_TCP_pose`: x y z and a
rotation vector rx ry rz, base frame), `sensor` the fingertip frame whose z axis is the outward
normal of the taxel array (RigInfo.sensor_to_tcp is its pose in the TCP frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from schemas.rotations import rotate_rows as rotate
from schemas.rotations import rotvec_to_matrix_rows as rotvec_to_matrix

__all__ = ["F64", "SensorKinematics", "rotate", "rotvec_to_matrix", "sensor_kinematics"]

F64 = npt.NDArray[np.float64]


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
    # One rotation per row for its three vectors.
    stacked = np.stack([v_base, omega_base, tcp_force[:, 0:3]], axis=1)
    sensor = rotate(tcp_rotvec[:, None, :], stacked, inverse=True) @ r_tcp_sensor
    return SensorKinematics(velocity_mps=sensor[:, 0], omega_radps=sensor[:, 1], force_n=sensor[:, 2])
