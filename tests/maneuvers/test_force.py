"""The normal-force PID and contact phases against a spring plant with a one-cycle delay."""

from __future__ import annotations

import numpy as np
import pytest

from maneuvers.errors import ManeuverError
from maneuvers.force import ContactPhase, ForceConfig, ForceController, ForcePid, PidConfig

DT = 0.008  # 125 Hz, a CB3 controller


class SpringPlant:
    """A fingertip `depth_m` below (positive) or above the surface; force = k x indentation."""

    def __init__(self, stiffness_npm: float = 5000.0, depth_m: float = -0.003) -> None:
        self.k = stiffness_npm
        self.depth_m = depth_m
        self.surface_rate_mps = 0.0  # the surface moving away (a curved surface sliding past)
        self._pending = 0.0

    @property
    def force_n(self) -> float:
        return self.k * max(self.depth_m, 0.0)

    def step(self, velocity_mps: float) -> None:
        # The command acts one cycle late, like speedL through RTDE.
        self.depth_m += (self._pending - self.surface_rate_mps) * DT
        self._pending = velocity_mps


def _run(controller: ForceController, plant: SpringPlant, seconds: float) -> list[float]:
    forces = []
    for _ in range(int(seconds / DT)):
        forces.append(plant.force_n)
        plant.step(controller.step(plant.force_n, DT))
        if controller.phase is ContactPhase.SETTLE and controller.settled:
            controller.begin_regulation()
    return forces


@pytest.mark.parametrize("target", [2.5, 5.0, 7.5])
def test_approach_settle_regulate_reaches_the_set_point(target: float) -> None:
    config = ForceConfig()
    controller = ForceController(config, target)
    plant = SpringPlant()
    forces = _run(controller, plant, 3.0)
    assert controller.phase is ContactPhase.REGULATE
    assert forces[-1] == pytest.approx(target, abs=0.05)
    assert max(forces) < config.max_force_n
    assert max(forces) < target + 1.0  # little overshoot on contact


def test_approach_descends_at_the_approach_speed_until_contact() -> None:
    config = ForceConfig(approach_speed_mps=0.004)
    controller = ForceController(config, 5.0)
    assert controller.step(0.0, DT) == pytest.approx(0.004)
    assert controller.phase.value == "approach"
    for _ in range(int(config.approach_max_travel_m / 0.004 / DT) + 1):
        controller.step(0.1, DT)
    assert controller.approach_exhausted
    controller.step(1.0, DT)
    assert controller.phase is ContactPhase.SETTLE


def test_integral_tracks_a_receding_surface_without_steady_error() -> None:
    controller = ForceController(ForceConfig(), 5.0)
    plant = SpringPlant()
    _run(controller, plant, 2.0)
    # The surface falls away at 1 cm/s, within the PID's output limit (1.5 cm/s: under the approach
    # ceiling with the FT300's reading lag); faster recession is the surface feedforward's job.
    plant.surface_rate_mps = 0.01
    forces = _run(controller, plant, 3.0)
    assert forces[-1] == pytest.approx(5.0, abs=0.05)
    assert min(forces) > 0.5  # contact kept through the step


def test_output_is_bounded_and_never_presses_past_the_limit() -> None:
    config = ForceConfig(pid=PidConfig(output_limit_mps=0.01))
    controller = ForceController(config, 5.0)
    controller.step(1.0, DT)
    assert abs(controller.step(-100.0, DT)) <= 0.01
    assert controller.step(config.max_force_n, DT) == pytest.approx(-0.01)
    assert controller.step(50.0, DT) < 0


def test_anti_windup_limits_overshoot_after_long_saturation() -> None:
    pid = ForcePid(PidConfig(output_limit_mps=0.005, integral_limit_mps=0.004))
    for _ in range(1000):  # stuck far from the set-point: output saturated
        assert pid.step(5.0, 0.0, DT) == pytest.approx(0.005)
    assert pid.integral_mps == 0.0  # conditional integration: no windup while saturated
    # Error reverses: the output leaves saturation at once instead of unwinding a huge integral.
    assert pid.step(5.0, 7.0, DT) < 0.005


def test_no_derivative_kick_on_set_point_step() -> None:
    pid = ForcePid(PidConfig(kp_mps_per_n=0.0, ki_mps_per_ns=0.0, kd_mps_per_nps=0.01))
    assert pid.step(2.0, 2.0, DT) == 0.0
    assert pid.step(7.0, 2.0, DT) == 0.0  # same measurement: no derivative action
    assert pid.step(7.0, 3.0, DT) < 0.0  # rising force: derivative opposes it


def test_derivative_is_filtered() -> None:
    slow = ForcePid(
        PidConfig(
            kp_mps_per_n=0.0,
            ki_mps_per_ns=0.0,
            kd_mps_per_nps=0.01,
            derivative_filter_s=0.1,
            output_limit_mps=1.0,
        )
    )
    raw = ForcePid(
        PidConfig(
            kp_mps_per_n=0.0,
            ki_mps_per_ns=0.0,
            kd_mps_per_nps=0.01,
            derivative_filter_s=0.0,
            output_limit_mps=1.0,
        )
    )
    rng = np.random.default_rng(0)
    noise = rng.normal(5.0, 0.1, 500)
    a = [slow.step(5.0, f, DT) for f in noise]
    b = [raw.step(5.0, f, DT) for f in noise]
    assert np.std(a[50:]) < 0.2 * np.std(b[50:])


@pytest.mark.parametrize("target", [0.2, 10.0, 12.0, float("nan")])
def test_set_points_outside_the_envelope_are_rejected(target: float) -> None:
    with pytest.raises(ManeuverError, match="set-point"):
        ForceController(ForceConfig(), target)


def test_config_validation() -> None:
    with pytest.raises(ManeuverError, match=r"pid\.output_limit_mps must be positive"):
        PidConfig(output_limit_mps=0.0)
    with pytest.raises(ManeuverError, match="contact_threshold_n"):
        ForceConfig(contact_threshold_n=20.0)
