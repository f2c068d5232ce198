"""Friction at the contact patch: an elastic rubber patch that sticks, then slips.

The patch (the rubber in contact) is tied to the fingertip by the rubber's shear stiffness
(Mindlin: ``k_t = 8 G a`` translational, ``k_r = 16/3 G a^3`` torsional, ``a`` the contact
radius) and rests on the surface by friction. While it sticks the rubber shears as the fingertip
moves; once the shear load exceeds ``mu_s * N`` it slips, and friction weakens from ``mu_s`` to
``mu_k`` over a characteristic slip distance (slip-weakening, as in rate-and-state friction),
scaled by the surface's friction texture; it re-sticks when the patch stops, and the static
friction heals back to ``mu_s`` over ``healing_time_s`` of sticking. The patch has a small effective mass
(fixed natural frequency) so slip onset rings and texture excites micro-vibration whose
amplitude grows with sliding speed. Vectors are 2-D in the contact's tangent basis; all floats
(this runs several times per controller cycle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class FrictionConfig:
    """Friction and rubber-shear parameters."""

    mu_static: float = 0.9
    mu_kinetic: float = 0.6
    weakening_distance_m: float = 0.0005
    healing_time_s: float = 0.3
    shear_modulus_pa: float = 1.2e5
    patch_frequency_hz: float = 150.0
    damping_ratio: float = 0.3
    stick_speed_m_s: float = 2e-4

    def __post_init__(self) -> None:
        if not 0 < self.mu_kinetic <= self.mu_static:
            raise ValueError("Friction needs 0 < mu_kinetic <= mu_static.")
        if self.weakening_distance_m <= 0 or self.healing_time_s <= 0:
            raise ValueError("Friction weakening distance and healing time must be positive.")
        if self.shear_modulus_pa <= 0 or self.patch_frequency_hz <= 0:
            raise ValueError("Friction shear modulus and patch frequency must be positive.")
        if not 0 <= self.damping_ratio < 2:
            raise ValueError("Friction damping ratio must be in [0, 2).")


@dataclass
class _Axis:
    """One degree of freedom pair: elastic displacement and slip velocity of the patch."""

    disp: list[float]
    vel: list[float]
    stuck: bool = True
    slid: float = 0.0  # distance slipped since the last stick (m, or rad x arm)


class ContactPatch:
    """The patch's translational (2-D) and torsional (1-D) stick-slip state."""

    def __init__(self, config: FrictionConfig) -> None:
        self.config = config
        self._omega = 2.0 * math.pi * config.patch_frequency_hz
        self.reset()

    def reset(self) -> None:
        self.trans = _Axis([0.0, 0.0], [0.0, 0.0])
        self.rot = _Axis([0.0], [0.0])
        self.tool_force = (0.0, 0.0)
        self.tool_torque = 0.0

    def rebase(self, c11: float, c12: float, c21: float, c22: float) -> None:
        """Re-express the 2-D state in a new tangent basis (c_ij = new_i . old_j)."""
        for vec in (self.trans.disp, self.trans.vel):
            x, y = vec
            vec[0], vec[1] = c11 * x + c12 * y, c21 * x + c22 * y

    @property
    def slipping_translational(self) -> bool:
        return not self.trans.stuck

    @property
    def slipping_rotational(self) -> bool:
        return not self.rot.stuck

    @property
    def shear_m(self) -> tuple[float, float]:
        return self.trans.disp[0], self.trans.disp[1]

    @property
    def twist_rad(self) -> float:
        return self.rot.disp[0]

    def _mu_sliding(self, slid: float) -> float:
        cfg = self.config
        weakening = math.exp(-slid / cfg.weakening_distance_m)
        return cfg.mu_kinetic + (cfg.mu_static - cfg.mu_kinetic) * weakening

    def step(
        self,
        h_s: float,
        *,
        normal_n: float,
        radius_m: float,
        tip_velocity: tuple[float, float],
        tip_spin_rad_s: float,
        mu_factor: float,
    ) -> None:
        """Advance by h: tip_velocity is the rubber's material velocity at the contact."""
        g = self.config.shear_modulus_pa
        k_t = 8.0 * g * radius_m
        k_r = 16.0 / 3.0 * g * radius_m**3
        r_eff = 3.0 * math.pi / 16.0 * radius_m
        scale = normal_n * mu_factor
        fx, fy = self._advance(self.trans, h_s, k=k_t, friction_scale=scale,
                               tip_v=tip_velocity, arm_m=1.0)  # fmt: skip
        self.tool_force = (fx, fy)
        (mz,) = self._advance(self.rot, h_s, k=k_r, friction_scale=scale * r_eff,
                              tip_v=(tip_spin_rad_s,), arm_m=r_eff)  # fmt: skip
        self.tool_torque = mz

    def _advance(
        self,
        axis: _Axis,
        h: float,
        *,
        k: float,
        friction_scale: float,
        tip_v: tuple[float, ...],
        arm_m: float,
    ) -> tuple[float, ...]:
        """One semi-implicit Euler step; returns the load the rubber passes to the tool."""
        mass = k / self._omega**2
        c = 2.0 * self.config.damping_ratio * math.sqrt(k * mass)
        dims = range(len(tip_v))
        spring = [-k * axis.disp[i] - c * (axis.vel[i] - tip_v[i]) for i in dims]
        load = math.sqrt(sum(f * f for f in spring))
        static_limit = self._mu_sliding(axis.slid) * friction_scale
        if axis.stuck:
            axis.slid *= math.exp(-h / self.config.healing_time_s)
            if load > static_limit:
                axis.stuck = False
        if not axis.stuck:
            speed = math.sqrt(sum(v * v for v in axis.vel))
            ref = axis.vel if speed > 1e-12 else spring
            ref_norm = speed if speed > 1e-12 else max(load, 1e-12)
            mu = self._mu_sliding(axis.slid)
            new_v = [
                axis.vel[i] + h * (spring[i] - mu * friction_scale * ref[i] / ref_norm) / mass for i in dims
            ]
            reversed_ = sum(new_v[i] * axis.vel[i] for i in dims) < 0.0
            new_speed = math.sqrt(sum(v * v for v in new_v))
            slow = new_speed * arm_m < self.config.stick_speed_m_s
            if (reversed_ or slow) and load <= static_limit:
                axis.stuck = True
                new_v = [0.0 for _ in dims]
            axis.vel = new_v
            axis.slid += h * new_speed * arm_m
        else:
            axis.vel = [0.0 for _ in dims]
        for i in dims:
            axis.disp[i] += h * (axis.vel[i] - tip_v[i])
        return tuple(-f for f in spring)
