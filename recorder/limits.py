"""The motion limits and their hard ceilings: one validator for rig files and campaign plans.

A rig file's ``[limits]`` (`recorder.rigfile.RigLimits`) and a plan's ``[rig.safety]``
(`maneuvers.safety.SafetyLimits`) both subclass `MotionLimits`, so the same ``__post_init__``
checks both (the dependency direction is maneuvers → recorder → schemas, so the shared part lives
here). A limit can be lowered freely; it can never be raised past its ceiling. docs/safety.md
lists every ceiling and why it is where it is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Final

from recorder.errors import RecorderConfigError

Vec3 = tuple[float, float, float]

#: DESIGN §4: the normal force is never above 10 N (the TakkTile's rubber and barometers).
FORCE_CEILING_N: Final = 10.0
#: The labeller marks samples at ≥ 0.3 m/s invalid: a faster arm records nothing usable.
SPEED_CEILING_MPS: Final = 0.25
#: The UR10's wrist joints turn at most 180 °/s; rotation about the normal is the wrist's.
ANGULAR_SPEED_CEILING_RADPS: Final = math.pi
#: The UR10's reach (1300 mm): every workspace coordinate stays within this of the base.
REACH_M: Final = 1.3


class LimitError(RecorderConfigError):
    """A motion limit is not a positive finite number, or lies above its hard ceiling."""


def ceiling_message(name: str, value: float, unit: str, ceiling: float, why: str) -> str:
    """``NAME: VALUE UNIT exceeds the ceiling CEILING UNIT (WHY)`` — one wording for every ceiling."""
    return f"{name}: {value:g} {unit} exceeds the ceiling {ceiling:g} {unit} ({why})"


_SCALARS: Final = (
    ("max_force_n", "N", FORCE_CEILING_N, "DESIGN §4: never above 10 N"),
    ("max_speed_mps", "m/s", SPEED_CEILING_MPS, "the labeller's 0.3 m/s validity bound"),
    ("max_angular_speed_radps", "rad/s", ANGULAR_SPEED_CEILING_RADPS, "the UR10 wrist's 180 °/s"),
)


@dataclass(frozen=True, kw_only=True)
class MotionLimits:
    """Force, speed, angular speed and a base-frame workspace box, each under its ceiling."""

    #: How messages name the fields: ``limits.max_force_n`` (rig file), ``safety.…`` (plans).
    prefix: ClassVar[str] = "limits"

    max_force_n: float = 10.0
    max_speed_mps: float = 0.1
    max_angular_speed_radps: float = 1.0
    workspace_min_m: Vec3 = (-1.3, -1.3, -0.5)
    workspace_max_m: Vec3 = (1.3, 1.3, 1.3)

    def __post_init__(self) -> None:
        p = self.prefix
        for name, unit, ceiling, why in _SCALARS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise LimitError(f"{p}.{name} must be a number, got {value!r}.")
            if not (math.isfinite(value) and value > 0):
                raise LimitError(f"{p}.{name} must be positive, got {value!r}.")
            if value > ceiling:
                raise LimitError(ceiling_message(f"{p}.{name}", value, unit, ceiling, why) + ".")
        for name in ("workspace_min_m", "workspace_max_m"):
            _check_corner(f"{p}.{name}", getattr(self, name))
        lo, hi = self.workspace_min_m, self.workspace_max_m
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise LimitError(
                f"{p}.workspace_min_m {list(lo)} must be below {p}.workspace_max_m {list(hi)} on every axis."
            )

    def outside(self, position_m: Sequence[float]) -> str | None:
        """A description of how `position_m` leaves the workspace, or None if inside."""
        for axis, value, lo, hi in zip(
            "xyz", position_m, self.workspace_min_m, self.workspace_max_m, strict=False
        ):
            if value < lo:
                return f"{axis} = {value:.4f} m is below the workspace minimum {lo:.4f} m"
            if value > hi:
                return f"{axis} = {value:.4f} m is above the workspace maximum {hi:.4f} m"
        return None


def _check_corner(name: str, value: Sequence[float]) -> None:
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if len(value) != 3 or not numbers or not all(math.isfinite(v) for v in value):
        raise LimitError(f"{name} must be 3 finite numbers [m], got {list(value)!r}.")
    far = max(value, key=abs)
    if abs(far) > REACH_M:
        raise LimitError(
            f"{name} {list(value)}: {far:g} m lies beyond the ceiling ±{REACH_M:g} m "
            "(the UR10's reach from its base)."
        )
