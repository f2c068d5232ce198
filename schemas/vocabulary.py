"""The words every package shares: surfaces and their standard radii, maneuver phases, message types.

Said once here so a new surface, radius or phase is one edit. `Phase` mirrors the `PHASE_*`
constants of `schemas/msg/ManeuverState.msg`; `msg_phase_constants` reads them from that file so a
test can hold the two together.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from enum import IntEnum
from importlib import resources
from types import MappingProxyType
from typing import Final

# -- surfaces ----------------------------------------------------------------------------------

PLANAR: Final = "planar"
SPHERE: Final = "sphere"
CYLINDER: Final = "cylinder"
CYLINDER_X: Final = "cylinder-x"
CYLINDER_Y: Final = "cylinder-y"

#: Surface kinds as the trial metadata stores them (a cylinder's axis is a separate field) and as
#: the bag importer takes them.
SURFACE_KINDS: Final = (PLANAR, SPHERE, CYLINDER)
CYLINDER_AXES: Final = ("x", "y")
#: Surface conditions: the kind with the cylinder's axis folded in (plans, simulator, labeller).
SURFACES: Final = (PLANAR, SPHERE, CYLINDER_X, CYLINDER_Y)

#: The lab's curved surfaces: a 1.5 in sphere and a 2 in cylinder.
SPHERE_RADIUS_M: Final = 0.0381
CYLINDER_RADIUS_M: Final = 0.0508

#: Standard radius of every curved surface name, kind or condition.
STANDARD_RADIUS_M: Final[Mapping[str, float]] = MappingProxyType(
    {
        SPHERE: SPHERE_RADIUS_M,
        CYLINDER: CYLINDER_RADIUS_M,
        CYLINDER_X: CYLINDER_RADIUS_M,
        CYLINDER_Y: CYLINDER_RADIUS_M,
    }
)


def standard_radius_m(surface: str) -> float | None:
    """The standard radius of a surface name (None for planar or an unknown name)."""
    return STANDARD_RADIUS_M.get(surface)


def radii_text(unit: str = "m") -> str:
    """The standard radii for help texts: "sphere 0.0381 m, cylinder 0.0508 m" (or in mm)."""
    scale, digits = (1000.0, 1) if unit == "mm" else (1.0, 4)
    return (
        f"sphere {SPHERE_RADIUS_M * scale:.{digits}f} {unit}, "
        f"cylinder {CYLINDER_RADIUS_M * scale:.{digits}f} {unit}"
    )


# -- maneuver phases ---------------------------------------------------------------------------


class Phase(IntEnum):
    """Maneuver phases; the values are ManeuverState's PHASE_* constants (tested against the .msg)."""

    IDLE = 0
    APPROACH = 1
    SETTLE = 2
    STATIC = 3
    SLIDE = 4
    ROTATE = 5
    RETRACT = 6
    ABORT = 7

    @property
    def label(self) -> str:
        """The lower-case name shown in views and tables ("slide")."""
        return self.name.lower()


_CONSTANT = re.compile(r"^\s*uint8\s+PHASE_([A-Z_]+)\s*=\s*(\d+)\s*(?:#.*)?$")


def msg_phase_constants() -> dict[str, int]:
    """The PHASE_* constants as ManeuverState.msg declares them (name without prefix → value)."""
    text = (resources.files("schemas") / "msg" / "ManeuverState.msg").read_text(encoding="utf-8")
    found: dict[str, int] = {}
    for line in text.splitlines():
        if match := _CONSTANT.match(line):
            found[match.group(1)] = int(match.group(2))
    return found


def phase_names() -> dict[int, str]:
    """Phase codes → names, as /maneuver/state carries them (4 → "slide")."""
    return {int(p): p.label for p in Phase}


# -- message types -----------------------------------------------------------------------------

MSG_PACKAGE: Final = "slipkit_msgs"
TAKKTILE_RAW_TYPE: Final = "slipkit_msgs/msg/TakkTileRaw"
TAKKTILE_PRESSURE_TYPE: Final = "slipkit_msgs/msg/TakkTilePressure"
ROBOT_STATE_TYPE: Final = "slipkit_msgs/msg/RobotState"
SYNC_SAMPLE_TYPE: Final = "slipkit_msgs/msg/SyncSample"
MANEUVER_STATE_TYPE: Final = "slipkit_msgs/msg/ManeuverState"
FT_WRENCH_TYPE: Final = "slipkit_msgs/msg/FtWrench"
DETECTOR_OUTPUT_TYPE: Final = "slipkit_msgs/msg/DetectorOutput"
DIAGNOSTIC_ARRAY_TYPE: Final = "diagnostic_msgs/msg/DiagnosticArray"
