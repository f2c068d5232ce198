"""Normal-force regulation: a PID whose output is the fingertip's velocity along its normal.

Sign convention: the normal force is positive when the fingertip presses on the surface, and the
output velocity is positive toward the surface (sensor +z). The plant is close to an integrator
(force rate = contact stiffness x normal velocity), so a PI term tracks a drifting surface (a
curved surface passing under a sliding fingertip) without a steady error.

`ForceController` sequences the contact phases: approach (descend slowly until the force passes a
contact threshold), settle (regulate until the force has stayed near the set-point for a while)
and regulate (the maneuver itself). Retracting is the executor's job (a move, not a velocity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from maneuvers.ceilings import MAX_APPROACH_TRAVEL_M, MAX_RETRACT_DISTANCE_M, MAX_SETTLE_S
from maneuvers.errors import ManeuverError
from recorder.limits import FORCE_CEILING_N, SPEED_CEILING_MPS, ceiling_message

#: Hard ceilings of the fields (unit, ceiling, why); the approach speed's physical ceiling depends
#: on the executor's timing too and is checked with it (`maneuvers.executor.check_maneuver`).
_CEILINGS: dict[str, tuple[str, float, str]] = {
    "max_force_n": ("N", FORCE_CEILING_N, "docs/hardware.md §3: never above 10 N"),
    "approach_max_travel_m": ("m", MAX_APPROACH_TRAVEL_M, "a surface is a few mm below the start"),
    "retract_distance_m": ("m", MAX_RETRACT_DISTANCE_M, "a few mm clear the surface"),
    "retract_speed_mps": ("m/s", SPEED_CEILING_MPS, "the speed ceiling"),
    "settle_hold_s": ("s", MAX_SETTLE_S, "settling takes a second or two"),
    "settle_timeout_s": ("s", MAX_SETTLE_S, "settling takes a second or two"),
}


def _check(name: str, value: float, *, positive: bool = False) -> None:
    ok = math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        kind = "positive" if positive else "zero or positive"
        raise ManeuverError(f"{name} must be {kind}, got {value!r}.")
    ceiling = _CEILINGS.get(name.split(".", 1)[1])
    if ceiling is not None and value > ceiling[1]:
        unit, limit, why = ceiling
        raise ManeuverError(ceiling_message(name, value, unit, limit, why) + ".")


@dataclass(frozen=True, kw_only=True)
class PidConfig:
    """Gains and limits of the normal-force PID (velocity output, m/s per N)."""

    kp_mps_per_n: float = 0.006
    ki_mps_per_ns: float = 0.05  # (m/s) per (N s)
    kd_mps_per_nps: float = 0.0  # (m/s) per (N/s), on the measurement only
    derivative_filter_s: float = 0.02  # first-order low-pass on the measured force rate
    output_limit_mps: float = 0.015  # bound on the commanded normal speed (under the approach ceiling)
    integral_limit_mps: float = 0.04  # bound on the integral term's contribution

    def __post_init__(self) -> None:
        _check("pid.kp_mps_per_n", self.kp_mps_per_n)
        _check("pid.ki_mps_per_ns", self.ki_mps_per_ns)
        _check("pid.kd_mps_per_nps", self.kd_mps_per_nps)
        _check("pid.derivative_filter_s", self.derivative_filter_s)
        _check("pid.output_limit_mps", self.output_limit_mps, positive=True)
        _check("pid.integral_limit_mps", self.integral_limit_mps)


class ForcePid:
    """PID with conditional integration and a clamped integral (anti-windup), derivative on the
    filtered measurement (no kick on set-point steps), and a bounded output."""

    def __init__(self, config: PidConfig) -> None:
        self.config = config
        self.integral_mps = 0.0
        self._rate_nps = 0.0
        self._last_n: float | None = None

    def reset(self, integral_mps: float = 0.0) -> None:
        """Forget the history (bumpless start from `integral_mps`)."""
        lim = self.config.integral_limit_mps
        self.integral_mps = min(max(integral_mps, -lim), lim)
        self._rate_nps = 0.0
        self._last_n = None

    def step(self, target_n: float, measured_n: float, dt_s: float) -> float:
        """One control cycle: the normal velocity to command [m/s]."""
        c = self.config
        error = target_n - measured_n
        if self._last_n is not None and dt_s > 0:
            raw = (measured_n - self._last_n) / dt_s
            alpha = dt_s / (c.derivative_filter_s + dt_s)
            self._rate_nps += alpha * (raw - self._rate_nps)
        self._last_n = measured_n
        unsat = c.kp_mps_per_n * error + self.integral_mps - c.kd_mps_per_nps * self._rate_nps
        out = min(max(unsat, -c.output_limit_mps), c.output_limit_mps)
        # Integrate only when that does not push further into saturation.
        if out == unsat or (unsat > out) != (error > 0):
            lim = c.integral_limit_mps
            integral = self.integral_mps + c.ki_mps_per_ns * error * dt_s
            self.integral_mps = min(max(integral, -lim), lim)
        return out


@dataclass(frozen=True, kw_only=True)
class ForceConfig:
    """Contact phases and force limits."""

    pid: PidConfig = field(default_factory=PidConfig)
    max_force_n: float = 10.0
    contact_threshold_n: float = 0.5
    approach_speed_mps: float = 0.005
    approach_max_travel_m: float = 0.03
    settle_force_rate_nps: float = 20.0  # the set-point ramps up from contact at this rate
    settle_tolerance_n: float = 0.25
    settle_hold_s: float = 0.3
    settle_timeout_s: float = 3.0
    retract_distance_m: float = 0.01
    retract_speed_mps: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "max_force_n",
            "contact_threshold_n",
            "approach_speed_mps",
            "approach_max_travel_m",
            "settle_force_rate_nps",
            "settle_tolerance_n",
            "settle_hold_s",
            "settle_timeout_s",
            "retract_distance_m",
            "retract_speed_mps",
        ):
            _check(f"force.{name}", getattr(self, name), positive=True)
        if self.contact_threshold_n >= self.max_force_n:
            raise ManeuverError(
                f"force.contact_threshold_n ({self.contact_threshold_n} N) must be below "
                f"force.max_force_n ({self.max_force_n} N)."
            )

    def check_target(self, target_n: float) -> None:
        """Raise unless `target_n` is a usable set-point."""
        if not (math.isfinite(target_n) and self.contact_threshold_n < target_n < self.max_force_n):
            raise ManeuverError(
                f"The force set-point {target_n} N must lie between the contact threshold "
                f"{self.contact_threshold_n} N and the force limit {self.max_force_n} N."
            )


class ContactPhase(Enum):
    """Where the force controller is."""

    APPROACH = "approach"
    SETTLE = "settle"
    REGULATE = "regulate"


class ForceController:
    """The normal velocity for each control cycle, through approach, settle and regulate."""

    def __init__(self, config: ForceConfig, target_force_n: float) -> None:
        config.check_target(target_force_n)
        self.config = config
        self.target_force_n = target_force_n
        self.pid = ForcePid(config.pid)
        self.phase = ContactPhase.APPROACH
        self.approach_travel_m = 0.0
        self.search_travel_m = 0.0  # descent since contact was lost (after the approach)
        self.settle_elapsed_s = 0.0
        self.in_band_s = 0.0
        self.setpoint_n = target_force_n

    @property
    def settled(self) -> bool:
        """The force has stayed within the settle tolerance for the hold time."""
        return self.in_band_s >= self.config.settle_hold_s

    @property
    def settle_timed_out(self) -> bool:
        """Settling has taken longer than allowed."""
        return self.settle_elapsed_s >= self.config.settle_timeout_s

    @property
    def approach_exhausted(self) -> bool:
        """The approach, or the search after a lost contact, went its maximum distance."""
        limit = self.config.approach_max_travel_m
        return self.approach_travel_m >= limit or self.search_travel_m >= limit

    def begin_regulation(self) -> None:
        """Switch from settling to regulating during the maneuver (keeps the integral)."""
        self.phase = ContactPhase.REGULATE

    def step(self, measured_force_n: float, dt_s: float) -> float:
        """Normal velocity [m/s, + toward the surface] for this cycle."""
        c = self.config
        if measured_force_n >= c.max_force_n:
            return -c.pid.output_limit_mps  # never keep pressing past the limit
        if self.phase is ContactPhase.APPROACH:
            if measured_force_n < c.contact_threshold_n:
                self.approach_travel_m += c.approach_speed_mps * dt_s
                return c.approach_speed_mps
            self.phase = ContactPhase.SETTLE
            self.pid.reset()
            self.setpoint_n = measured_force_n
        if self.phase is ContactPhase.SETTLE:
            # A ramped set-point keeps the integral from winding up on the initial large error.
            self.setpoint_n = min(self.setpoint_n + c.settle_force_rate_nps * dt_s, self.target_force_n)
        out = self.pid.step(self.setpoint_n, measured_force_n, dt_s)
        if measured_force_n < c.contact_threshold_n:
            # Contact lost: search at the approach speed, never at the PID's full output.
            out = min(out, c.approach_speed_mps)
            self.search_travel_m += max(out, 0.0) * dt_s
        else:
            self.search_travel_m = 0.0
        if self.phase is ContactPhase.SETTLE:
            self.settle_elapsed_s += dt_s
            near = abs(self.target_force_n - measured_force_n) <= c.settle_tolerance_n
            self.in_band_s = self.in_band_s + dt_s if near else 0.0
        return out
