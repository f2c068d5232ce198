"""The controller's own TCP force estimate (`actual_TCP_force`), as coarse as UR documents it.

`actual_TCP_force` reports the environment's force on the tool in the base frame (pressing down
on the surface gives +Fz, see docs/hardware.md §6) minus the reference taken by zeroFtSensor;
`ft_raw_wrench` is the same reading without the zero reference.

The error model per generation (figures and sources in docs/sim-force.md):

* white noise, σ = precision / 3 per sample;
* a bias that drifts slowly (Ornstein–Uhlenbeck, stationary σ = accuracy / 3, time constant
  `drift_tau_s`); zeroFtSensor removes the bias of the moment, not the noise, and the bias
  then wanders off again;
* CB3 only: its estimate comes from joint currents, so joint friction reads as a force opposing
  the TCP's motion, ``friction_n · tanh(|v| / friction_speed_m_s)``.

``ideal`` is kinder than any UR: a small offset and little noise, for tests of emulator
mechanics that need an exact estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from sim.world_rotations import Vec

TcpForceModel = Literal["documented", "ideal"]


@dataclass(frozen=True, kw_only=True)
class ForceEstimateSpec:
    """One generation's documented figures (±, in N and N·m) and the model's time scales."""

    force_precision_n: float
    torque_precision_nm: float
    force_accuracy_n: float
    torque_accuracy_nm: float
    drift_tau_s: float = 30.0
    friction_n: float = 0.0
    friction_speed_m_s: float = 0.005

    @property
    def noise_std(self) -> Vec:
        return np.array([self.force_precision_n / 3] * 3 + [self.torque_precision_nm / 3] * 3)

    @property
    def bias_std(self) -> Vec:
        return np.array([self.force_accuracy_n / 3] * 3 + [self.torque_accuracy_nm / 3] * 3)


#: CB3: UR staff give ±10 N / ±5 N·m for the joint-current estimate and no separate accuracy,
#: so the same figure bounds the bias.
CB3_ESTIMATE = ForceEstimateSpec(
    force_precision_n=10.0,
    torque_precision_nm=5.0,
    force_accuracy_n=10.0,
    torque_accuracy_nm=5.0,
    friction_n=3.0,
)
#: e-Series (UR10e spec sheet): the flange F/T sensor, 5.0 N / 0.2 N·m precision, 5.5 N / 0.5 N·m accuracy.
E_SERIES_ESTIMATE = ForceEstimateSpec(
    force_precision_n=5.0, torque_precision_nm=0.2, force_accuracy_n=5.5, torque_accuracy_nm=0.5
)
#: Not a UR: what the sim offered before, for tests that need a clean estimate.
IDEAL_ESTIMATE = ForceEstimateSpec(
    force_precision_n=0.15, torque_precision_nm=0.006, force_accuracy_n=4.5, torque_accuracy_nm=0.15,
    drift_tau_s=math.inf,
)  # fmt: skip

ESTIMATES = {"cb3": CB3_ESTIMATE, "e-series": E_SERIES_ESTIMATE}


class FtSensor:
    """Bias (drifting) + white noise (+ friction on CB3); `zero()` takes the current bias as reference."""

    def __init__(self, rng: np.random.Generator, spec: ForceEstimateSpec, dt_s: float) -> None:
        self.spec = spec
        self._rng = rng
        self._noise_std = spec.noise_std
        self._bias_std = spec.bias_std
        # The exact discretisation of the OU process: b' = a·b + sqrt(1 - a²)·σ·N(0, 1).
        self._decay = math.exp(-dt_s / spec.drift_tau_s)
        self._kick = math.sqrt(1.0 - self._decay**2)
        self.bias = rng.normal(0.0, 1.0, 6) * self._bias_std  # the bias at power-up
        self.reference = np.zeros(6)
        self.raw = self.bias.copy()
        self.zeroed = self.raw - self.reference

    def update(self, true_wrench: Vec, tcp_velocity: Vec) -> None:
        """Take one reading of the true environment wrench on the tool."""
        draws = self._rng.normal(0.0, 1.0, 12)  # one call: noise, then the bias's step
        if self._kick:
            self.bias = self._decay * self.bias + self._kick * self._bias_std * draws[6:]
        self.raw = true_wrench + self.bias + draws[:6] * self._noise_std + self._friction(tcp_velocity)
        self.zeroed = self.raw - self.reference

    def _friction(self, v: Vec) -> Vec:
        spec = self.spec
        speed = float(np.linalg.norm(v))
        out = np.zeros(6)
        if spec.friction_n and speed > 1e-9:
            # Opposing the motion, as the environment's force would: more current to move.
            out[:3] = -spec.friction_n * math.tanh(speed / spec.friction_speed_m_s) * (v / speed)
        return out

    def zero(self, true_wrench: Vec) -> None:
        """zeroFtSensor: the current noise-free reading (true wrench + bias) becomes zero."""
        self.reference = true_wrench + self.bias
        self.zeroed = self.raw - self.reference

    def reset(self) -> None:
        self.reference = np.zeros(6)
