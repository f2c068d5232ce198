"""One maneuver by hand, recorded as a trial of a plan (`slipkit run-one`, a terminal UI).

`one_trial_plan` turns a base plan and a `ManualManeuver` into a `Plan` of just that maneuver's
trials (one per repeat), on one of the base plan's surfaces (with its start pose), with the base
plan's rig, safety envelope and output directory. The one-off plan is written as the TOML-level
table a plan file would hold and validated by the loader itself (`maneuvers.plan.parse_plan`), so
a value the plan file would refuse is refused here with the same `PlanError` and the same words
(``plan.maneuvers[0].speeds[0]: 0.4 m/s exceeds the speed limit 0.1 m/s``); nothing is checked
twice. Its trials are named ``manual-STAMP-…`` so they never clash with the plan's own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Literal

from maneuvers.errors import PlanError
from maneuvers.plan import Plan, RigSettings, SurfaceSpec, TrialSpec, parse_plan
from schemas.metadata import TrialInfo

__all__ = ["STAMP_FORMAT", "ManualManeuver", "default_stamp", "manual_plan_table", "one_trial_plan"]

#: The default stamp in trial names: the UTC time the one-off plan is built, to the second.
STAMP_FORMAT = "%Y%m%dT%H%M%S"
ManualKind = Literal["asterisk", "pendulum", "static"]

#: ManualManeuver fields that are a list of set-points in a plan entry, and that list's key.
_LISTED = {"speed_mps": "speeds", "angular_speed_radps": "angular_speeds"}
#: Fields of the plan itself rather than of its maneuver entry.
_TOP = {"force_n": "forces", "repeats": "repeats"}


@dataclass(frozen=True, kw_only=True)
class ManualManeuver:
    """One maneuver's parameters, as a plan's ``[[maneuvers]]`` entry gives them (one value each).

    None leaves a parameter to the plan loader's default; a parameter the kind does not take is
    refused by the loader as an unknown key. The values are checked by `one_trial_plan` (the
    loader's own validation), not here.
    """

    kind: ManualKind
    force_n: float  # N, the normal-force set-point
    repeats: int = 1
    # asterisk: strokes at speed_mps along each direction (a set name of plan.DIRECTION_SETS or degrees)
    speed_mps: float | None = None
    directions: str | tuple[str | float, ...] | None = None
    stroke_length_m: float | None = None
    accel_mps2: float | None = None
    # pendulum: rotations about the contact normal
    angular_speed_radps: float | None = None
    amplitude_rad: float | None = None
    swings: int | None = None
    accel_radps2: float | None = None
    # static: a hold in contact
    hold_s: float | None = None
    # asterisk and pendulum: the pauses (s)
    pause_before_s: float | None = None
    pause_turn_s: float | None = None
    pause_between_s: float | None = None
    pause_after_s: float | None = None

    def entry(self) -> dict[str, Any]:
        """The ``[[maneuvers]]`` entry a plan file would hold for this maneuver."""
        table: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("kind", *_TOP) or value is None:
                continue
            if f.name in _LISTED:
                table[_LISTED[f.name]] = [value]
            elif f.name == "directions":
                table["directions"] = [value] if isinstance(value, str) else list(value)
            else:
                table[f.name] = value
        return table


def default_stamp() -> str:
    """Now, in UTC, as `STAMP_FORMAT` (second resolution)."""
    return datetime.now(UTC).strftime(STAMP_FORMAT)


def one_trial_plan(plan: Plan, surface: str, maneuver: ManualManeuver, *, stamp: str | None = None) -> Plan:
    """A plan of `maneuver` alone (`maneuver.repeats` trials) on `surface` of `plan`.

    `PlanError` (the loader's) for an invalid value, or when `plan` has no trial on `surface`."""
    spec, info = _surface(plan, surface)
    stamp = default_stamp() if stamp is None else stamp
    one = parse_plan(
        manual_plan_table(plan, spec, info, maneuver, stamp), default_name=plan.name, source=plan.source
    )
    # the trials are no entry of the base plan's [[maneuvers]]: say so in their metadata
    trials = tuple(
        dataclasses.replace(t, info=dataclasses.replace(t.info, plan=f"{plan.name}:manual"))
        for t in one.trials
    )
    return dataclasses.replace(one, trials=trials)


def manual_plan_table(
    plan: Plan, surface: SurfaceSpec, info: TrialInfo, maneuver: ManualManeuver, stamp: str
) -> dict[str, Any]:
    """The TOML-level table of the one-off plan (what its plan file would decode to)."""
    escaped = stamp.replace("{", "{{").replace("}", "}}")  # literal text in a str.format template
    return {
        "name": plan.name,
        "surfaces": [_surface_table(surface)],
        "forces": [maneuver.force_n],
        "repeats": maneuver.repeats,
        "operator": info.operator,
        "notes": info.notes,
        "output": {
            "directory": str(plan.output_dir),
            "name": f"manual-{escaped}-{{plan}}-{{surface}}-{{maneuver}}-{{speed}}-{{force}}-r{{repeat}}",
        },
        "rig": rig_table(plan.rig),
        "maneuvers": [maneuver.entry()],
    }


def _surface(plan: Plan, name: str) -> tuple[SurfaceSpec, TrialInfo]:
    """The surface as the plan's trials on it have it (its start pose, radius, material)."""
    trial: TrialSpec | None = next((t for t in plan.trials if t.surface.name == name), None)
    if trial is None:
        listed = ", ".join(dict.fromkeys(t.surface.name for t in plan.trials))
        raise PlanError(f"plan.surfaces: the plan has no surface {name!r}; its surfaces: {listed}")
    return trial.surface, trial.info


def _surface_table(surface: SurfaceSpec) -> dict[str, Any]:
    table: dict[str, Any] = {"name": surface.name, "material": surface.material}
    if surface.radius_m is not None:
        table["radius_m"] = surface.radius_m
    if surface.start_pose is not None:
        table["start_pose"] = list(surface.start_pose)
    return table


# ---- the rig, back to its TOML keys ---------------------------------------------------------------


def rig_table(rig: RigSettings) -> dict[str, Any]:
    """``[rig]`` as a plan file would give `rig` (the loader reads it back to an equal RigSettings)."""
    ex = rig.executor
    table: dict[str, Any] = {
        "robot": rig.robot_url,
        "takktile": rig.takktile_url,
        "contact_gap_m": rig.contact_gap_m,
        "fingertip_radius_m": rig.fingertip_radius_m,
        "surface_feedforward": rig.surface_feedforward,
        "frame_rate_hz": rig.frame_rate_hz,
        "sim_controller": rig.sim_controller,
        "controller": rig.controller,
        # the force source's reading lag follows from [rig.force_sensor]: no key sets it
        **_values(ex, skip=("force", "safety", "force_lag_s")),
        "force_sensor": {
            "source": rig.force_sensor,
            "url": rig.force_url,
            "mount_rotation": list(rig.force_mount.rotation),
            "tip_m": list(rig.force_mount.tip_m),
            "tool_cog_m": list(rig.force_mount.tool_cog_m),
            "tool_mass_kg": rig.force_mount.tool_mass_kg,
        },
        "safety": _values(ex.safety),
        # the force limit is the safety section's (the loader refuses it under [rig.force])
        "force": {**_values(ex.force, skip=("pid", "max_force_n")), "pid": _values(ex.force.pid)},
    }
    if rig.start_pose is not None:
        table["start_pose"] = list(rig.start_pose)
    return table


def _values(config: object, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """A config dataclass's fields as TOML values (tuples as arrays)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):  # type: ignore[arg-type]  # a dataclass instance
        if f.name not in skip:
            value = getattr(config, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out
