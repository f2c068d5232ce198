"""The wrist force/torque reading: the true contact wrench plus an offset and seeded noise.

`actual_TCP_force` reports the environment's force on the tool in the base frame (pressing down
on the surface gives +Fz, see ur-rtde.md §9) minus the reference taken by zeroFtSensor;
`ft_raw_wrench` is the same reading without the zero reference.
"""

from __future__ import annotations

import numpy as np

from sim.world_rotations import Vec


class FtSensor:
    """Offset + white noise; `zero()` takes the current mean reading as reference."""

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        offset: Vec | None = None,
        force_noise_n: float = 0.05,
        torque_noise_nm: float = 0.002,
    ) -> None:
        self._rng = rng
        self.offset = (
            offset
            if offset is not None
            else np.concatenate([rng.normal(0.0, 1.5, 3), rng.normal(0.0, 0.05, 3)])
        )
        self._noise_std = np.array([force_noise_n] * 3 + [torque_noise_nm] * 3)
        self.reference = np.zeros(6)
        self.raw = self.offset.copy()
        self.zeroed = self.raw - self.reference

    def update(self, true_wrench: Vec) -> None:
        """Take one reading of the true environment wrench on the tool."""
        noise = self._rng.normal(0.0, 1.0, 6) * self._noise_std
        self.raw = true_wrench + self.offset + noise
        self.zeroed = self.raw - self.reference

    def zero(self, true_wrench: Vec) -> None:
        """zeroFtSensor: the current (noise-free) reading becomes zero."""
        self.reference = true_wrench + self.offset
        self.zeroed = self.raw - self.reference

    def reset(self) -> None:
        self.reference = np.zeros(6)
