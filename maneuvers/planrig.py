"""One rig model for `slipkit run --rig rig.toml`: the rig file supplies the rig, the plan overrides it.

The rig file's keys that a plan's ``[rig]`` also has (device URLs, frame rate, the force sensor and
its mounting, every ``[limits]`` key) become defaults under the plan's ``[rig]`` before the plan is
read, so a plan key beats the rig file's key by key and every value goes through the plan's own
checks (a rig file's speed limit bounds the plan's speeds exactly as the plan's own would). The
keys only the recorder uses (the TCP offset, the sensor pose, the TakkTile row, the sync mode, ...)
stay in the rig file's `RigConfig`; `recorder_rig` lays the plan's merged values over it for the
trial metadata (``software.configuration.rig``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from recorder.limits import SafetyLimits
from recorder.rigfile import RigConfig, RigFile

if TYPE_CHECKING:  # plan.py reads plans through with_rig_file
    from maneuvers.plan import Plan

#: rig-file key → (its place under the plan's [rig], how to get its value from a RigConfig)
_SHARED: dict[str, tuple[tuple[str, ...], Callable[[RigConfig], Any]]] = {
    "robot.url": (("robot",), lambda r: r.robot_url),
    "takktile.url": (("takktile",), lambda r: r.takktile_url),
    "recording.rate_hz": (("frame_rate_hz",), lambda r: r.rate_hz),
    "force.source": (("force_sensor", "source"), lambda r: r.force_source),
    "force.url": (("force_sensor", "url"), lambda r: r.force_url),
    "force.mount_rotation": (("force_sensor", "mount_rotation"), lambda r: r.force_mount.rotation),
    "force.tip_m": (("force_sensor", "tip_m"), lambda r: r.force_mount.tip_m),
    "force.tool_mass_kg": (("force_sensor", "tool_mass_kg"), lambda r: r.force_mount.tool_mass_kg),
    "force.tool_cog_m": (("force_sensor", "tool_cog_m"), lambda r: r.force_mount.tool_cog_m),
}


def _limit(name: str) -> Callable[[RigConfig], Any]:
    return lambda rig: getattr(rig.limits, name)


_SHARED.update(
    {f"limits.{f.name}": (("safety", f.name), _limit(f.name)) for f in dataclasses.fields(SafetyLimits)}
)


def rig_file_defaults(rig: RigFile) -> dict[str, Any]:
    """The rig file's shared keys as a plan's ``[rig]`` table (TOML values: lists, not tuples)."""
    table: dict[str, Any] = {}
    for key in sorted(rig.given):
        if key not in _SHARED:
            continue  # the recorder's alone
        where, value_of = _SHARED[key]
        value = value_of(rig.config)
        node = table
        for part in where[:-1]:
            node = node.setdefault(part, {})
        node[where[-1]] = list(value) if isinstance(value, tuple) else value
    return table


def with_rig_file(data: dict[str, Any], rig: RigFile) -> dict[str, Any]:
    """The plan document with the rig file's values under ``[rig]`` wherever the plan has none."""
    own = data.get("rig", {})
    if not isinstance(own, dict):
        return data  # not a table: the plan's reader says so
    return {**data, "rig": _merged(rig_file_defaults(rig), own)}


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        below = out.get(key)
        out[key] = _merged(below, value) if isinstance(below, dict) and isinstance(value, dict) else value
    return out


def recorder_rig(plan: Plan, base: RigConfig | None = None) -> RigConfig:
    """The rig the recorder stores for each trial: `base` (the rig file's, or the defaults) with the
    plan's merged values. The force source is the TCP's until a trial opens its wrist sensor (the
    campaign then records that one)."""
    rig = plan.rig
    return (base or RigConfig()).with_overrides(
        robot_url=rig.robot_url,
        takktile_url=rig.takktile_url,
        rate_hz=rig.frame_rate_hz,
        force_source="tcp",
        force_url="",
        force_mount=rig.force_mount,
        limits=rig.executor.safety,
    )
