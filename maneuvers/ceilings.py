"""Hard ceilings on the maneuver parameters, and the approach-speed model (docs/safety.md).

The envelope's own ceilings (force, speeds, workspace) live in `recorder.limits`, shared with rig
files. The ones here bound what a plan or a config may ask of the executor, so that every trial
is finite, fits the arm, and cannot press the fingertip past the force limit.

**Approach speed.** The fingertip descends at `v` until the measured force passes the contact
threshold. The force is seen at most one control cycle after its source reports it (a wrist
sensor reports it a reading lag late: `maneuvers.force_sources.reading_lag_s`), and the new command
acts one command latency later (``t_d = (1 + latency) · cycle + lag``); the arm then brakes
at ``a``. Over that distance the contact stiffens at most to its stiffness at the force limit
(the Hertz contact ``F = K d^1.5`` is convex), and the rubber's damping adds ``c · v``::

    peak = threshold + k · (v · t_d + v² / 2a) + c · v  ≤  max_force_n

The ceiling is the `v` at which the two sides are equal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

from maneuvers.errors import SafetyError
from maneuvers.paths import Profile
from recorder.limits import FORCE_CEILING_N, SPEED_CEILING_MPS, ceiling_message

if TYPE_CHECKING:  # the executor imports this module
    from maneuvers.executor import ExecutorConfig

# -- the contact model: the stiffest supported contact -------------------------------------------

#: Hertz constant of the TakkTile dome on the plane (the emulator's `WorldConfig.hertz_k_n_m15`;
#: the plane has the largest effective radius of the supported surfaces, so it is the stiffest).
HERTZ_K_N_PER_M15: Final = 1.3e5
#: The rubber's normal damping (the emulator's `WorldConfig.normal_damping_n_s_m`).
CONTACT_DAMPING_N_S_PER_M: Final = 40.0
#: The slowest supported controller's state rate (CB3, 125 Hz): no cycle is shorter than its.
SLOWEST_CONTROLLER_HZ: Final = 125.0

# -- executor settings (the approach ceiling depends on them, so they are bounded too) ------------

CONTROL_RATE_RANGE_HZ: Final = (50.0, 500.0)  # e-Series streams at 500 Hz; below 50 Hz the PID lags
MAX_LATENCY_CYCLES: Final = 10
MAX_ACCEL_MPS2: Final = 10.0  # speedL/moveL/stop accelerations: the emulator's protective braking
MAX_MOVE_TOLERANCE_M: Final = 0.005
MAX_POSITION_GAIN_PER_S: Final = 50.0
MAX_POLL_S: Final = 0.002  # a quarter of the CB3's cycle

# -- maneuvers ------------------------------------------------------------------------------------

MAX_STROKE_LENGTH_M: Final = 0.1  # the surfaces are a few cm across (sphere r = 38 mm)
MAX_AMPLITUDE_RAD: Final = math.pi  # ±π from any start stays inside the wrist's ±2π
MAX_DIRECTIONS: Final = 360  # one per degree
MAX_SWINGS: Final = 100
MAX_HOLD_S: Final = 300.0  # any one hold or pause
MAX_TRIAL_S: Final = 600.0  # the wrist force reading is zeroed once per trial: it drifts
MAX_CAMPAIGN_S: Final = 24 * 3600.0  # an operator attends the rig; split longer campaigns
MAX_REPEATS: Final = 1000
MAX_TRIALS: Final = 10_000
MAX_APPROACH_TRAVEL_M: Final = 0.1
MAX_RETRACT_DISTANCE_M: Final = 0.1
MAX_SETTLE_S: Final = 60.0
MAX_FRAME_RATE_HZ: Final = 1000.0


def contact_stiffness_n_per_m(force_n: float) -> float:
    """dF/dd of the stiffest contact where it presses with `force_n`: ``1.5 K^(2/3) F^(1/3)``."""
    return float(1.5 * HERTZ_K_N_PER_M15 ** (2.0 / 3.0) * force_n ** (1.0 / 3.0))


@dataclass(frozen=True, kw_only=True)
class ApproachModel:
    """How hard an approach at a given speed can press before the arm has stopped."""

    max_force_n: float
    contact_threshold_n: float
    control_rate_hz: float
    latency_cycles: int
    decel_mps2: float  # the slowest braking the executor may use (speedL or stop)
    sensor_lag_s: float = 0.0  # how late the force source reports a force (force_sources.reading_lag_s)

    @property
    def stiffness_n_per_m(self) -> float:
        return contact_stiffness_n_per_m(self.max_force_n)

    @property
    def cycle_s(self) -> float:
        """One control cycle: the executor's, never shorter than the slowest controller's."""
        return 1.0 / min(self.control_rate_hz, SLOWEST_CONTROLLER_HZ)

    @property
    def delay_s(self) -> float:
        """From the force crossing the threshold to the arm starting to brake."""
        return (1 + self.latency_cycles) * self.cycle_s + self.sensor_lag_s

    def travel_m(self, speed_mps: float) -> float:
        """How far past the threshold the fingertip goes: the delay, then the braking."""
        return speed_mps * self.delay_s + speed_mps**2 / (2.0 * self.decel_mps2)

    def peak_force_n(self, speed_mps: float) -> float:
        """The model's bound on the force an approach at `speed_mps` reaches."""
        elastic = self.stiffness_n_per_m * self.travel_m(speed_mps)
        return self.contact_threshold_n + elastic + CONTACT_DAMPING_N_S_PER_M * speed_mps

    @property
    def ceiling_mps(self) -> float:
        """The approach speed whose peak force is the force limit (the positive quadratic root)."""
        k = self.stiffness_n_per_m
        a = k / (2.0 * self.decel_mps2)
        b = k * self.delay_s + CONTACT_DAMPING_N_S_PER_M
        c = self.max_force_n - self.contact_threshold_n
        return 2.0 * c / (b + math.sqrt(b * b + 4.0 * a * c))  # = (-b + √(b² + 4ac)) / 2a, stably

    def describe(self) -> str:
        """The model's numbers, for error messages."""
        return (
            f"the {self.max_force_n:g} N limit must stop a {self.stiffness_n_per_m / 1e3:.1f} kN/m "
            f"contact within {self.delay_s * 1e3:.0f} ms + braking at {self.decel_mps2:g} m/s²; "
            "see docs/safety.md"
        )


def approach_model(config: ExecutorConfig) -> ApproachModel:
    """The approach model of an executor configuration (it brakes at the slower of its speedL
    acceleration and its stop deceleration)."""
    return ApproachModel(
        max_force_n=config.force.max_force_n,
        contact_threshold_n=config.force.contact_threshold_n,
        control_rate_hz=config.control_rate_hz,
        latency_cycles=config.command_latency_cycles,
        decel_mps2=min(config.speed_accel_mps2, config.stop_decel_mps2),
        sensor_lag_s=config.force_lag_s,
    )


def check_executor(config: ExecutorConfig, where: str = "executor") -> None:
    """Raise `SafetyError` naming ``WHERE.field`` if a setting lies above its ceiling; `where` is
    ``executor`` (code) or ``plan.rig`` (a plan's keys)."""
    rate_lo, rate_hi = CONTROL_RATE_RANGE_HZ
    if not rate_lo <= config.control_rate_hz <= rate_hi:
        raise SafetyError(
            f"{where}.control_rate_hz: {config.control_rate_hz:g} Hz is outside {rate_lo:g}..{rate_hi:g} Hz "
            "(the e-Series streams at 500 Hz; the force PID is tuned for 125 Hz)."
        )
    bounded = (
        ("command_latency_cycles", "cycles", MAX_LATENCY_CYCLES, "a command shows within a cycle or two"),
        ("speed_accel_mps2", "m/s²", MAX_ACCEL_MPS2, "the controller's protective braking"),
        ("stop_decel_mps2", "m/s²", MAX_ACCEL_MPS2, "the controller's protective braking"),
        ("move_accel_mps2", "m/s²", MAX_ACCEL_MPS2, "the controller's protective braking"),
        ("move_timeout_s", "s", MAX_TRIAL_S, "the per-trial ceiling"),
        ("zero_settle_s", "s", MAX_SETTLE_S, "a rest of a fraction of a second"),
        ("move_tolerance_m", "m", MAX_MOVE_TOLERANCE_M, "arrival must mean at the start pose"),
        ("position_gain_per_s", "1/s", MAX_POSITION_GAIN_PER_S, "a faster pull oscillates"),
        ("position_correction_mps", "m/s", SPEED_CEILING_MPS, "the speed ceiling"),
        ("poll_s", "s", MAX_POLL_S, "a poll must be shorter than a cycle"),
    )
    for name, unit, ceiling, why in bounded:
        value = getattr(config, name)
        if value > ceiling:
            raise SafetyError(ceiling_message(f"{where}.{name}", value, unit, ceiling, why) + ".")
    model = approach_model(config)
    # The approach must stop within the configured limit. The PID's push toward the surface (it
    # pushes that fast only far below its set-point, e.g. right after contact) must stop within
    # the hard ceiling: a lowered limit is then kept by the envelope's force-limit stop.
    checks = (
        ("force.approach_speed_mps", config.force.approach_speed_mps, model),
        (
            "force.pid.output_limit_mps",
            config.force.pid.output_limit_mps,
            dataclasses.replace(model, max_force_n=FORCE_CEILING_N),
        ),
    )
    for name, speed, limit in checks:
        ceiling = limit.ceiling_mps
        if speed > ceiling:
            raise SafetyError(
                f"{where}.{name}: {speed:g} m/s exceeds the approach-speed ceiling {ceiling:.4f} m/s "
                f"(at {speed:g} m/s the fingertip could press {limit.peak_force_n(speed):.0f} N: "
                f"{limit.describe()})."
            )


def check_profile(profile: Profile) -> None:
    """Raise `SafetyError` if a profile is longer, wider or turns further than its ceilings."""
    if profile.duration_s > MAX_TRIAL_S:
        raise SafetyError(
            ceiling_message(
                "The profile's duration", profile.duration_s, "s", MAX_TRIAL_S, "the per-trial ceiling"
            )
            + "."
        )
    if profile.max_excursion_m > MAX_STROKE_LENGTH_M:
        raise SafetyError(
            ceiling_message(
                "The profile's stroke",
                profile.max_excursion_m,
                "m",
                MAX_STROKE_LENGTH_M,
                "the stroke ceiling",
            )
            + "."
        )
    if profile.max_rotation_rad > MAX_AMPLITUDE_RAD:
        raise SafetyError(
            ceiling_message(
                "The profile's rotation",
                profile.max_rotation_rad,
                "rad",
                MAX_AMPLITUDE_RAD,
                "the amplitude ceiling",
            )
            + "."
        )
