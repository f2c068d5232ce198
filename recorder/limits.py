"""The safety limits and their hard ceilings: one class, one set of defaults, for rig files and plans.

A rig file's ``[limits]`` and a plan's ``[rig.safety]`` are both `SafetyLimits`; `slipkit run
--rig` starts from the rig file's and lets the plan override them key by key. It lives in the
recorder because the dependency direction is maneuvers → recorder → schemas (the recorder only
stores the limits; the maneuvers enforce them). A limit can be lowered freely; it can never be
raised past its ceiling. docs/safety.md lists every ceiling and why it is where it is.

Where the two former models disagreed, the default is the more conservative one: 0.1 m/s (not
0.25), 1 rad/s (not 2: the thesis's pendulum speed, so its maneuvers fit), and a workspace whose
floor is the base's plane z = 0 (not −0.5 m: nothing we record happens below the table the base
stands on). A plan or rig file that needs more says so (both example campaigns,
maneuvers/example_plans/, do).
Messages name the field alone (``max_speed_mps: …``); the TOML reader puts the key path in front.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from recorder.errors import RecorderConfigError

Vec3 = tuple[float, float, float]

#: docs/hardware.md §3: the normal force is never above 10 N (the TakkTile's rubber and barometers).
FORCE_CEILING_N: Final = 10.0
#: The labeller marks samples at ≥ 0.3 m/s invalid: a faster arm records nothing usable.
SPEED_CEILING_MPS: Final = 0.25
#: The UR10's wrist joints turn at most 180 °/s; rotation about the normal is the wrist's.
ANGULAR_SPEED_CEILING_RADPS: Final = math.pi
#: The UR10's reach (1300 mm): every workspace coordinate stays within this of the base.
REACH_M: Final = 1.3


class LimitError(RecorderConfigError):
    """A safety limit is not a positive finite number, or lies above its hard ceiling.

    `field` names the offending field, so a file reader can name its key path instead."""

    def __init__(self, message: str, *, field: str = "") -> None:
        super().__init__(message)
        self.field = field


def ceiling_message(name: str, value: float, unit: str, ceiling: float, why: str) -> str:
    """``NAME: VALUE UNIT exceeds the ceiling CEILING UNIT (WHY)`` — one wording for every ceiling."""
    return f"{name}: {value:g} {unit} exceeds the ceiling {ceiling:g} {unit} ({why})"


#: Longest silence of the controller before the link counts as lost (the arm keeps its last
#: speedL meanwhile: at the speed ceiling 0.25 m/s, 0.5 s is 125 mm).
STALE_CEILING_S: Final = 0.5

_SCALARS: Final = (
    ("max_force_n", "N", FORCE_CEILING_N, "docs/hardware.md §3: never above 10 N"),
    ("max_speed_mps", "m/s", SPEED_CEILING_MPS, "the labeller's 0.3 m/s validity bound"),
    ("max_angular_speed_radps", "rad/s", ANGULAR_SPEED_CEILING_RADPS, "the UR10 wrist's 180 °/s"),
    ("stale_after_s", "s", STALE_CEILING_S, "the arm keeps its last speed meanwhile"),
)


@dataclass(frozen=True, kw_only=True)
class SafetyLimits:
    """Force, speeds, a base-frame workspace box the TCP must stay inside, and how long the
    controller may stay silent; each under its ceiling."""

    max_force_n: float = 10.0
    max_speed_mps: float = 0.1
    max_angular_speed_radps: float = 1.0
    workspace_min_m: Vec3 = (-1.3, -1.3, 0.0)
    workspace_max_m: Vec3 = (1.3, 1.3, 1.3)
    stale_after_s: float = 0.25  # no new controller state this long: treat the link as lost

    def __post_init__(self) -> None:
        for name, unit, ceiling, why in _SCALARS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise LimitError(f"{name} must be a number, got {value!r}.", field=name)
            if not (math.isfinite(value) and value > 0):
                raise LimitError(f"{name} must be positive, got {value!r}.", field=name)
            if value > ceiling:
                raise LimitError(ceiling_message(name, value, unit, ceiling, why) + ".", field=name)
        for name in ("workspace_min_m", "workspace_max_m"):
            _check_corner(name, getattr(self, name))
        lo, hi = self.workspace_min_m, self.workspace_max_m
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise LimitError(
                f"workspace_min_m {list(lo)} must be below workspace_max_m {list(hi)} on every axis.",
                field="workspace_min_m",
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
        raise LimitError(f"{name} must be 3 finite numbers [m], got {list(value)!r}.", field=name)
    far = max(value, key=abs)
    if abs(far) > REACH_M:
        raise LimitError(
            f"{name} {list(value)}: {far:g} m lies beyond the ceiling ±{REACH_M:g} m "
            "(the UR10's reach from its base).",
            field=name,
        )
