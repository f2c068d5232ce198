"""The world model: a TakkTile fingertip's rubber dome against a fixed surface (pure, seeded).

Conventions (everyone relies on them): base frame z up; the TCP points down at home, rotation
vector (pi, 0, 0); the sensor frame is the TCP frame, its z axis the sensor's outward normal
(toward the surface), so at home sensor +x = base +x and sensor +y = base -y. The surface's top
(the plane, or the sphere's / cylinder's apex) is at ``surface_top`` in the base frame.

Each `World.step` takes the TCP's pose and twist for the new controller cycle and, in fixed
sub-steps, computes the indentation (dome vs surface, plus surface micro-texture), the normal
force (Hertz ``F = k * d^1.5`` with a viscous term, stiffening when the rubber bottoms out), the
friction state (`sim.world_friction`), then the taxel pressures (`sim.world_taxels`): the
atmosphere, a per-taxel casting preload, a thermal term from the slowly drifting fingertip
temperature, the contact stress and a little physical noise. Nothing in the pressure is taken
from the velocity directly; it all comes through the contact mechanics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from schemas.vocabulary import STANDARD_RADIUS_M
from sim.world_friction import ContactPatch, FrictionConfig
from sim.world_geometry import SURFACES, ContactGeometry, Surface, Texture
from sim.world_rotations import Mat, Vec, cross3, matrix_to_pose
from sim.world_state import TAXEL_COUNT, WorldState
from sim.world_taxels import PatchLoads, TaxelField

__all__ = ["SURFACES", "World", "WorldConfig", "WorldState"]


@dataclass(frozen=True, kw_only=True)
class WorldConfig:
    """Geometry, rubber, friction and sensor parameters of the simulated fingertip and surface."""

    surface: str = "planar"
    surface_top_m: tuple[float, float, float] = (0.40, -0.30, 0.200)
    surface_radius_m: float = 0.0  # 0: the standard radius (sphere 1.5 in, cylinder 2 in)
    dome_radius_m: float = 0.025
    taxel_pitch_x_m: float = 0.006
    taxel_pitch_y_m: float = 0.006
    taxel_depth_m: float = 0.0075
    hertz_k_n_m15: float = 1.3e5
    normal_damping_n_s_m: float = 40.0
    bottom_out_m: float = 0.005
    bottom_out_stiffness_n_m: float = 5.0e4
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    texture_height_rms_m: float = 4e-6
    texture_friction_rms: float = 0.04
    atmosphere_kpa: float = 101.325
    preload_kpa: float = 1.5
    reference_temperature_c: float = 25.0
    temperature_sigma_c: float = 0.3
    temperature_tau_s: float = 300.0
    thermal_kpa_per_c: float = 0.15
    pressure_noise_kpa: float = 0.01
    substep_s: float = 0.0005
    seed: int = 0

    def __post_init__(self) -> None:
        if self.surface not in SURFACES:
            raise ValueError(f"Surface {self.surface!r} is not one of {', '.join(SURFACES)}.")
        positive = ("dome_radius_m", "taxel_depth_m", "hertz_k_n_m15", "substep_s")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"WorldConfig.{name} must be positive.")
        if self.surface_radius_m < 0:
            raise ValueError("WorldConfig.surface_radius_m must not be negative.")

    @property
    def radius_m(self) -> float:
        return self.surface_radius_m or STANDARD_RADIUS_M.get(self.surface, 0.0)


@dataclass
class _Thermal:
    offset_c: float = 0.0
    atmosphere_offset_kpa: float = 0.0


class World:
    """The simulated fingertip and surface; `step` once per controller cycle."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = cfg = config or WorldConfig()
        self._rng = np.random.default_rng([cfg.seed, 1])
        self.surface = Surface(kind=cfg.surface, top=np.array(cfg.surface_top_m),
                               radius_m=cfg.radius_m)  # fmt: skip
        self.texture = Texture.random(self._rng, height_rms_m=cfg.texture_height_rms_m,
                                      friction_rms=cfg.texture_friction_rms)  # fmt: skip
        self.field = TaxelField(pitch_x_m=cfg.taxel_pitch_x_m, pitch_y_m=cfg.taxel_pitch_y_m,
                                depth_m=cfg.taxel_depth_m)  # fmt: skip
        self.preload_kpa = self._rng.uniform(0.5, 1.5, TAXEL_COUNT) * cfg.preload_kpa
        self.patch = ContactPatch(cfg.friction)
        self.time_s = 0.0
        self._thermal = _Thermal()
        self._basis: tuple[Vec, Vec] | None = None
        self._prev_overlap: float | None = None
        self._normal_n = 0.0
        self.state = self._make_state(
            np.zeros(3), rot=np.diag([1.0, -1.0, -1.0]), twist=np.zeros(6), wrench=np.zeros(6),
            geom=None, stress_kpa=np.zeros(TAXEL_COUNT),
        )  # fmt: skip

    def reset(self) -> None:
        """Forget the contact (the arm was moved away); time and drift carry on."""
        self.patch.reset()
        self._basis = None
        self._prev_overlap = None
        self._normal_n = 0.0

    # -- the step -------------------------------------------------------------------------

    def step(self, position: Vec, rot: Mat, v: Vec, w: Vec, dt_s: float) -> Vec:
        """Advance by dt at the TCP pose/twist; returns the environment wrench on the tool."""
        cfg = self.config
        self.time_s += dt_s
        self._drift(dt_s)
        dome_centre = position - rot[:, 2] * cfg.dome_radius_m
        geom = self.surface.contact(dome_centre, cfg.dome_radius_m, rot[:, 0])
        wrench, loads = self._contact(geom, position, v, w, dt_s)
        stress = (
            self.field.pressures_kpa(loads, position, rot) if loads is not None else np.zeros(TAXEL_COUNT)
        )
        twist = np.concatenate([v, w])
        self.state = self._make_state(
            position, rot=rot, twist=twist, wrench=wrench,
            geom=geom if loads is not None else None, stress_kpa=stress,
        )  # fmt: skip
        return wrench

    def _drift(self, dt_s: float) -> None:
        """Ornstein-Uhlenbeck drift of the fingertip temperature and the atmosphere."""
        cfg, th = self.config, self._thermal
        a = math.exp(-dt_s / cfg.temperature_tau_s)
        noise = self._rng.normal(0.0, 1.0, 2) * math.sqrt(1.0 - a * a)
        th.offset_c = th.offset_c * a + cfg.temperature_sigma_c * float(noise[0])
        th.atmosphere_offset_kpa = th.atmosphere_offset_kpa * a + 0.02 * float(noise[1])

    def _rebase(self, geom: ContactGeometry) -> None:
        if self._basis is not None:
            old1, old2 = self._basis
            self.patch.rebase(float(geom.t1 @ old1), float(geom.t1 @ old2),
                              float(geom.t2 @ old1), float(geom.t2 @ old2))  # fmt: skip
        self._basis = (geom.t1, geom.t2)

    def _contact(
        self, geom: ContactGeometry, position: Vec, v: Vec, w: Vec, dt_s: float
    ) -> tuple[Vec, PatchLoads | None]:
        cfg = self.config
        overlap = geom.overlap_m
        rate = 0.0 if self._prev_overlap is None else (overlap - self._prev_overlap) / dt_s
        self._prev_overlap = overlap
        if overlap + 4 * cfg.texture_height_rms_m <= 0.0:
            self.reset()
            self._prev_overlap = overlap
            return np.zeros(6), None
        self._rebase(geom)
        arm = geom.point - position
        material_v = v + cross3(w, arm)
        tip_v = (float(material_v @ geom.t1), float(material_v @ geom.t2))
        normal_n, depth = self._substeps(geom, rate, tip_v, float(w @ geom.normal), dt_s)
        self._normal_n = normal_n
        if normal_n <= 0.0:
            return np.zeros(6), None
        t1, t2 = geom.t1, geom.t2
        fx, fy = self.patch.tool_force
        shear = fx * t1 + fy * t2
        force = normal_n * geom.normal + shear
        sx, sy = self.patch.shear_m
        centre = geom.point + sx * t1 + sy * t2
        torque = cross3(centre - position, force) + self.patch.tool_torque * geom.normal
        loads = PatchLoads(
            centre=centre, normal=geom.normal, t1=t1, t2=t2,
            semi_axis1_m=math.sqrt(geom.radius1_m * depth),
            semi_axis2_m=math.sqrt(geom.radius2_m * depth),
            twist_rad=self.patch.twist_rad, normal_n=normal_n, shear_n=shear,
            torsion_nm=self.patch.tool_torque,
        )  # fmt: skip
        return np.concatenate([force, torque]), loads

    def _substeps(
        self,
        geom: ContactGeometry,
        rate: float,
        tip_v: tuple[float, float],
        spin: float,
        dt_s: float,
    ) -> tuple[float, float]:
        """Normal force and friction in fixed sub-steps; returns (normal N, depth m)."""
        cfg = self.config
        k_eff = cfg.hertz_k_n_m15 * math.sqrt(geom.effective_radius_m / cfg.dome_radius_m)
        steps = max(1, round(dt_s / cfg.substep_s))
        h = dt_s / steps
        px, py = float(geom.point[0]), float(geom.point[1])
        t1x, t1y, t2x, t2y = (float(geom.t1[0]), float(geom.t1[1]),
                              float(geom.t2[0]), float(geom.t2[1]))  # fmt: skip
        normal_n = depth = 0.0
        patch = self.patch
        for _ in range(steps):
            sx, sy = patch.trans.disp
            height, dhx, dhy, mu_factor = self.texture.sample(
                px + sx * t1x + sy * t2x, py + sx * t1y + sy * t2y
            )
            depth = geom.overlap_m + height
            if depth <= 0.0:
                normal_n = 0.0
                patch.reset()
                continue
            vx, vy = patch.trans.vel
            texture_rate = dhx * (vx * t1x + vy * t2x) + dhy * (vx * t1y + vy * t2y)
            elastic = k_eff * depth**1.5
            if depth > cfg.bottom_out_m:
                elastic += cfg.bottom_out_stiffness_n_m * (depth - cfg.bottom_out_m)
            normal_n = max(0.0, elastic + cfg.normal_damping_n_s_m * (rate + texture_rate))
            radius = math.sqrt(geom.effective_radius_m * depth)
            patch.step(h, normal_n=normal_n, radius_m=radius, tip_velocity=tip_v,
                       tip_spin_rad_s=spin, mu_factor=mu_factor)  # fmt: skip
        return normal_n, depth

    # -- outputs --------------------------------------------------------------------------

    @property
    def temperature_c(self) -> float:
        return self.config.reference_temperature_c + self._thermal.offset_c

    def _make_state(
        self,
        position: Vec,
        *,
        rot: Mat,
        twist: Vec,
        wrench: Vec,
        geom: ContactGeometry | None,
        stress_kpa: Vec,
    ) -> WorldState:
        cfg = self.config
        noise = self._rng.normal(0.0, cfg.pressure_noise_kpa, TAXEL_COUNT)
        pressure = (
            cfg.atmosphere_kpa
            + self._thermal.atmosphere_offset_kpa
            + self.preload_kpa
            + cfg.thermal_kpa_per_c * self._thermal.offset_c
            + stress_kpa
            + noise
        )
        in_contact = geom is not None and self._normal_n > 0.0
        point = tuple(geom.point.tolist()) if geom is not None and in_contact else (0.0,) * 3
        return WorldState(
            time_s=self.time_s,
            pressure_kpa=tuple(pressure.tolist()),
            temperature_c=self.temperature_c,
            tcp_pose=tuple(matrix_to_pose(position, rot).tolist()),
            tcp_twist=tuple(twist.tolist()),
            contact_wrench=tuple(wrench.tolist()),
            normal_force_n=self._normal_n if in_contact else 0.0,
            contact_point=point,
            in_contact=in_contact,
            slipping_translational=in_contact and self.patch.slipping_translational,
            slipping_rotational=in_contact and self.patch.slipping_rotational,
        )
