"""Campaign plans: a TOML file → validated rig settings and a list of trial specs.

A plan sweeps surfaces × maneuvers × speeds × forces × repeats. Each (surface, maneuver entry,
speed, force, repeat) is one trial: asterisk strokes are recorded as maneuver "translation" (the
stroke directions travel in /maneuver/state), pendulums as "rotation", holds as "static". Every
value is checked, including against the safety envelope, before anything moves; a mistake names
its key and value: ``plan.forces[2]: 12.0 N exceeds the force limit 10.0 N``. Every motion
parameter also has a hard ceiling (`maneuvers.ceilings`, `recorder.limits`; docs/safety.md),
the approach speed a physical one: the force limit must still stop the arm in time.

A relative path in a plan (``output.directory``, and the default ``trials/NAME``) is relative to
the plan file's folder, not to the current directory. Trial names (``output.name``) must be safe
file names (`maneuvers.plannames`). The file itself is read with `recorder.configfile` bounds.

Layout (see maneuvers/example_plans/thesis_campaign.toml)::

    name = "thesis"                 # optional; default: the file's stem
    surfaces = ["planar", "sphere"] # or {name = "sphere", radius_m = 0.03, start_pose = [...]}
    forces = [2.5, 5.0]             # N
    repeats = 1
    [output]   directory, name (template)
    [rig]      robot, takktile, start_pose, ... [rig.safety] [rig.force] [rig.force.pid]
    [[maneuvers]]  kind = "asterisk" | "pendulum" | "static", with its parameters
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from maneuvers.arm import Vector6
from maneuvers.ceilings import (
    MAX_AMPLITUDE_RAD,
    MAX_CAMPAIGN_S,
    MAX_DIRECTIONS,
    MAX_FRAME_RATE_HZ,
    MAX_HOLD_S,
    MAX_REPEATS,
    MAX_STROKE_LENGTH_M,
    MAX_SWINGS,
    MAX_TRIAL_S,
    MAX_TRIALS,
    check_executor,
)
from maneuvers.errors import ManeuverError, PlanError
from maneuvers.executor import ExecutorConfig, check_maneuver
from maneuvers.force import ForceConfig, PidConfig
from maneuvers.force_sources import (
    FORCE_SENSORS,
    Generation,
    check_contact_threshold,
    check_target,
    reading_lag_s,
)
from maneuvers.paths import (
    OBLIQUE_DIRECTIONS_DEG,
    PRIMARY_DIRECTIONS_DEG,
    AsteriskSpec,
    ManeuverSpec,
    Pauses,
    PendulumSpec,
    Profile,
    StaticSpec,
    build_profile,
    trapezoid,
)
from maneuvers.planfile import (
    Table,
    at_most,
    boolean,
    convert,
    dataclass_from,
    number,
    plan_table,
    pose,
    positive,
    url,
)
from maneuvers.plannames import check_name, fill, path_problem
from maneuvers.planrig import with_rig_file
from maneuvers.safety import SafetyLimits
from recorder.configfile import ConfigFileError, read_toml
from recorder.errors import RecorderConfigError
from recorder.ft_mount import FtMount
from recorder.rigfile import URL_SCHEMES, RigFile
from schemas.errors import MetadataError
from schemas.metadata import TrialInfo
from schemas.vocabulary import SURFACES, standard_radius_m

#: The example plans shipped with slipkit (the demo, the thesis campaign); `slipkit init` copies them.
EXAMPLE_PLANS = Path(__file__).with_name("example_plans")
KIND_ALIASES = {
    "asterisk": "asterisk",
    "translation": "asterisk",
    "pendulum": "pendulum",
    "rotation": "pendulum",
    "static": "static",
}
METADATA_MANEUVER = {"asterisk": "translation", "pendulum": "rotation", "static": "static"}
DIRECTION_SETS = {
    "primary": PRIMARY_DIRECTIONS_DEG,
    "oblique": OBLIQUE_DIRECTIONS_DEG,
    "all": PRIMARY_DIRECTIONS_DEG + OBLIQUE_DIRECTIONS_DEG,
}
MAX_FINGERTIP_RADIUS_M = 0.1  # the TakkTile dome is 25 mm
DEFAULT_NAME = "{plan}-{index:03d}-{surface}-{maneuver}-{speed}-{force}-r{repeat}"


# ---- the plan's parts --------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class SurfaceSpec:
    """One surface of the campaign."""

    name: str  # planar, sphere, cylinder-x, cylinder-y
    radius_m: float | None = None
    material: str = "plastic"
    start_pose: Vector6 | None = None

    @property
    def kind(self) -> str:
        """The metadata surface kind: planar, sphere or cylinder."""
        return self.name.split("-")[0]

    @property
    def axis(self) -> str | None:
        """The cylinder's axis, x or y."""
        return self.name.split("-")[1] if "-" in self.name else None


@dataclass(frozen=True, kw_only=True)
class RigSettings:
    """Where the devices are and how the executor drives the arm."""

    robot_url: str = "ur://127.0.0.1"
    takktile_url: str = "takktile://usb"
    start_pose: Vector6 | None = None  # None: the arm's pose when the trial starts
    contact_gap_m: float = 0.005  # expected start-to-contact distance (estimates only)
    fingertip_radius_m: float = 0.025  # the rubber dome's radius, for the curved-surface feedforward
    surface_feedforward: bool = True  # follow curved surfaces' heights (else the PID alone)
    frame_rate_hz: float = 100.0
    sim_controller: Literal["cb3", "e-series"] = "cb3"
    controller: Generation = "cb3"  # the real arm's generation: what its TCP force resolves
    force_sensor: str = "ft300"  # what the executor regulates on: "ft300" or "tcp"
    force_url: str = ""  # the FT300 (ft300+serial://PORT or ft300+urcap://HOST); --sim sets it
    force_mount: FtMount = field(default_factory=FtMount)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)


@dataclass(frozen=True, kw_only=True)
class TrialEstimate:
    """Expected length and sample counts of one trial."""

    duration_s: float
    sync_samples: int
    maneuver_states: int


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """One trial of the campaign."""

    index: int
    name: str
    surface: SurfaceSpec
    kind: str  # asterisk, pendulum, static
    maneuver: ManeuverSpec
    target_force_n: float
    repeat: int
    entry: int  # index into the plan's [[maneuvers]]
    info: TrialInfo
    #: The maneuver's velocity profile (built once per maneuver, shared by its trials).
    profile: Profile = field(repr=False, compare=False)

    @property
    def speed_label(self) -> str:
        """Speed as used in names: 5cmps, 1radps, hold."""
        if isinstance(self.maneuver, AsteriskSpec):
            return f"{self.maneuver.speed_mps * 100:g}cmps"
        if isinstance(self.maneuver, PendulumSpec):
            return f"{self.maneuver.angular_speed_radps:g}radps"
        return "hold"


@dataclass(frozen=True, kw_only=True)
class Plan:
    """A validated campaign."""

    name: str
    source: str
    output_dir: Path
    name_template: str
    rig: RigSettings
    trials: tuple[TrialSpec, ...]

    def estimate(self, trial: TrialSpec) -> TrialEstimate:
        """Approach + settle + profile + retract, at the configured speeds."""
        ex = self.rig.executor
        fc = ex.force
        approach = self.rig.contact_gap_m / fc.approach_speed_mps
        settle = trial.target_force_n / fc.settle_force_rate_nps + fc.settle_hold_s + 0.2
        lift = trapezoid(fc.retract_distance_m, ex.move_speed_mps, ex.move_accel_mps2)[0]
        back = abs(fc.retract_distance_m - self.rig.contact_gap_m)
        home = trapezoid(back, ex.move_speed_mps, ex.move_accel_mps2)[0] if back > 0 else 0.0
        duration = approach + settle + trial.profile.duration_s + lift + home + 0.1
        return TrialEstimate(
            duration_s=duration,
            sync_samples=round(duration * self.rig.frame_rate_hz),
            maneuver_states=round(duration * ex.control_rate_hz),
        )

    def start_pose(self, trial: TrialSpec) -> Vector6 | None:
        """The trial's start pose (its surface's, else the rig's; None: wherever the arm is)."""
        return trial.surface.start_pose or self.rig.start_pose


# ---- parsing -----------------------------------------------------------------------------------


def load_plan(
    path: Path | str, *, default_start_pose: Vector6 | None = None, rig_file: RigFile | None = None
) -> Plan:
    """Read and validate a campaign plan file (its relative paths are relative to its folder).
    `default_start_pose` stands in for a plan without one (the simulated rig's), so its reach
    is checked too. With a `rig_file`, its values fill the plan's ``[rig]`` wherever the plan
    gives none (`maneuvers.planrig`)."""
    path = Path(path)
    try:
        data = read_toml(path, "plan")
    except ConfigFileError as exc:
        raise PlanError(str(exc)) from exc
    return parse_plan(
        data,
        default_name=path.stem,
        source=str(path),
        base_dir=path.parent,
        default_start_pose=default_start_pose,
        rig_file=rig_file,
    )


def parse_plan(
    data: dict[str, Any],
    *,
    default_name: str = "plan",
    source: str = "",
    base_dir: Path | None = None,
    default_start_pose: Vector6 | None = None,
    rig_file: RigFile | None = None,
) -> Plan:
    """Validate a decoded plan; relative paths are taken relative to `base_dir` when given; a
    `rig_file`'s values stand in for the plan's missing ``[rig]`` keys."""
    top = plan_table(data if rig_file is None else with_rig_file(data, rig_file), "plan")
    name = check_name(top.string("name", default_name), "plan.name", "the plan's name")
    rig = _rig(top.table("rig"), default_start_pose)
    output = top.table("output")
    output_dir = _directory(output, f"trials/{name}", base_dir)
    template = output.string("name", DEFAULT_NAME)
    output.finish()
    material = top.string("material", "plastic")
    ctx = _Context(
        name=name,
        template=template,
        rig=rig,
        surfaces=_surfaces(top, "surfaces", material, required=True),
        forces=_forces(top, "forces", rig, None),
        repeats=_repeats(top, "repeats", 1),
        material=material,
        operator=top.string("operator", ""),
        notes=top.string("notes", ""),
    )
    # After the set-points: "below what the source resolves" is the more useful message.
    threshold = rig.executor.force.contact_threshold_n
    where = "plan.rig.force.contact_threshold_n"
    check_contact_threshold(where, threshold, rig.force_sensor, rig.controller)
    entries = top.raw("maneuvers")
    if not isinstance(entries, list) or not entries:
        raise PlanError("plan.maneuvers: expected at least one [[maneuvers]] table")
    top.finish()

    trials: list[TrialSpec] = []
    expanded = [_entry(plan_table(e, f"plan.maneuvers[{i}]"), i, ctx) for i, e in enumerate(entries)]
    _check_count(expanded)
    for surface in _ordered_surfaces(expanded):
        for entry in expanded:
            for spec, force, repeat in entry.combinations(surface):
                trials.append(
                    _trial(
                        ctx,
                        index=len(trials),
                        surface=surface,
                        entry=entry,
                        spec=spec,
                        force=force,
                        repeat=repeat,
                    )
                )
    _unique(trials)
    plan = Plan(
        name=name, source=source, output_dir=output_dir, name_template=template, rig=rig, trials=tuple(trials)
    )
    _check_durations(plan)
    return plan


def _directory(table: Table, default: str, base_dir: Path | None) -> Path:
    """``output.directory``: a relative one is relative to the plan file's folder."""
    raw = table.string("directory", default)
    problem = path_problem(raw) if raw else "it is empty"
    if problem is not None:
        raise PlanError(f"{table.key('directory')}: {raw[:60]!r} cannot be a directory: {problem}")
    path = Path(raw).expanduser()
    return path if base_dir is None or path.is_absolute() else base_dir / path


def _check_durations(plan: Plan) -> None:
    """Each trial, and the whole campaign, within its duration ceiling."""
    total = 0.0
    for trial in plan.trials:
        duration = plan.estimate(trial).duration_s
        if duration > MAX_TRIAL_S:
            raise PlanError(
                f"plan.maneuvers[{trial.entry}]: trial {trial.name} would take {duration:.4g} s, above the "
                f"per-trial ceiling of {MAX_TRIAL_S:g} s (its approach, holds, strokes and pauses)"
            )
        total += duration
    if total > MAX_CAMPAIGN_S:
        raise PlanError(
            f"plan: the campaign would take {total / 3600:.1f} h, above the ceiling of "
            f"{MAX_CAMPAIGN_S / 3600:g} h; split it into several plans"
        )


def _check_count(entries: list[_Entry]) -> None:
    """Refuse a campaign too large to list before expanding it (a typo'd repeat count would hang)."""
    count = sum(len(e.specs) * len(e.forces) * e.repeats * len(e.surfaces) for e in entries)
    if count > MAX_TRIALS:
        raise PlanError(f"plan: {count} trials exceed the limit of {MAX_TRIALS}; split the campaign")


def _rig(table: Table, default_start_pose: Vector6 | None) -> RigSettings:
    safety = dataclass_from(SafetyLimits, table.table("safety"))
    force_table = table.table("force")
    pid = dataclass_from(PidConfig, force_table.table("pid"))
    if force_table.has("max_force_n"):
        raise PlanError(
            f"{force_table.key('max_force_n')}: set the force limit as plan.rig.safety.max_force_n"
        )
    force = dataclass_from(ForceConfig, force_table, {"pid": pid, "max_force_n": safety.max_force_n})
    sensor_table = table.table("force_sensor")
    sensor = sensor_table.string("source", "ft300")
    if sensor not in FORCE_SENSORS:
        raise PlanError(f"{sensor_table.key('source')}: {sensor!r} is not one of {', '.join(FORCE_SENSORS)}")
    # The source's reading lag is a fact of the device, not a setting: no key sets it.
    ex_kwargs: dict[str, Any] = {"force": force, "safety": safety, "force_lag_s": reading_lag_s(sensor)}
    hints = typing.get_type_hints(ExecutorConfig)
    for f in dataclasses.fields(ExecutorConfig):
        if f.name not in ex_kwargs and table.has(f.name):
            ex_kwargs[f.name] = convert(table.raw(f.name), hints[f.name], table.key(f.name))
    try:
        executor = ExecutorConfig(**ex_kwargs)
        check_executor(executor, "plan.rig")
    except PlanError:
        raise
    except ManeuverError as exc:
        message = str(exc)
        raise PlanError(message if message.startswith("plan.") else f"plan.rig: {exc}") from exc
    start = table.raw("start_pose")
    gap_key = table.key("contact_gap_m")
    gap = positive(table.number("contact_gap_m", 0.005), gap_key, "m")
    at_most(
        gap, gap_key, "m", force.approach_max_travel_m, "the approach's travel (force.approach_max_travel_m)"
    )
    controller = _generation(table, "controller", "cb3")
    force_url = sensor_table.string("url", "")
    if force_url and not force_url.startswith(URL_SCHEMES["force"]):
        raise PlanError(
            f"{sensor_table.key('url')}: {force_url!r} is not ft300+serial:///dev/ttyUSB0 or ft300+urcap://HOST"
        )
    mount = _mount(sensor_table)
    sensor_table.finish()
    radius_key = table.key("fingertip_radius_m")
    radius = positive(table.number("fingertip_radius_m", 0.025), radius_key, "m")
    rig = RigSettings(
        robot_url=url(table, "robot", "ur://127.0.0.1", "ur://", "ur://127.0.0.1"),
        takktile_url=url(table, "takktile", "takktile://usb", "takktile://", "takktile://usb"),
        start_pose=default_start_pose if start is None else pose(start, table.key("start_pose")),
        contact_gap_m=gap,
        fingertip_radius_m=at_most(radius, radius_key, "m", MAX_FINGERTIP_RADIUS_M, "the ceiling"),
        surface_feedforward=boolean(table, "surface_feedforward", True),
        frame_rate_hz=_frame_rate(table),
        sim_controller=_generation(table, "sim_controller", controller),
        controller=controller,
        force_sensor=sensor,
        force_url=force_url,
        force_mount=mount,
        executor=executor,
    )
    table.finish("safety", "force", "force_sensor")
    if rig.start_pose is not None:
        where = safety.outside(rig.start_pose[:3])
        if where is not None:
            whose = "" if start is not None else " (the rig's default: the plan gives none)"
            raise PlanError(f"plan.rig.start_pose{whose}: outside the workspace: {where}")
    return rig


def _frame_rate(table: Table) -> float:
    key = table.key("frame_rate_hz")
    rate = positive(table.number("frame_rate_hz", 100.0), key, "Hz")
    return at_most(rate, key, "Hz", MAX_FRAME_RATE_HZ, "the frame-rate limit")


def _duration(table: Table, key: str, default: float) -> float:
    """A hold or pause in s: finite (checked on read) and at most MAX_HOLD_S."""
    return at_most(table.number(key, default, "s"), table.key(key), "s", MAX_HOLD_S, "the ceiling")


def _generation(table: Table, key: str, default: Generation) -> Generation:
    value = table.string(key, default)
    if value == "cb3":
        return "cb3"
    if value == "e-series":
        return "e-series"
    raise PlanError(f"{table.key(key)}: {value!r} is not cb3 or e-series")


def _mount(table: Table) -> FtMount:
    """``[rig.force_sensor]``'s mounting keys (recorder.ft_mount.FtMount)."""
    values: dict[str, Any] = {}
    for key, name in (("mount_rotation", "rotation"), ("tip_m", "tip_m"), ("tool_cog_m", "tool_cog_m")):
        if table.has(key):
            vector = table.numbers(key, [], "m" if key != "mount_rotation" else "rad")
            if len(vector) != 3:
                raise PlanError(f"{table.key(key)}: expected 3 numbers, got {len(vector)}")
            values[name] = (vector[0], vector[1], vector[2])
    if table.has("tool_mass_kg"):
        values["tool_mass_kg"] = table.number("tool_mass_kg", 0.0, "kg")
    try:
        return FtMount(**values)
    except RecorderConfigError as exc:
        raise PlanError(f"{table.path}: {exc}") from exc


def _surfaces(table: Table, key: str, material: str, *, required: bool) -> list[SurfaceSpec]:
    if not table.has(key):
        if required:
            raise PlanError(f"{table.key(key)}: missing; list at least one of {', '.join(SURFACES)}")
        return []
    out: list[SurfaceSpec] = []
    for i, item in enumerate(table.array(key, [])):
        where = f"{table.key(key)}[{i}]"
        entry = plan_table({"name": item} if isinstance(item, str) else item, where)
        name = entry.string("name", "")
        if name not in SURFACES:
            raise PlanError(f"{where}: {name!r} is not a surface; use one of {', '.join(SURFACES)}")
        default_r = standard_radius_m(name)
        radius = entry.number("radius_m", default_r or 0.0, "m") if default_r else None
        if radius is not None:
            positive(radius, entry.key("radius_m"), "m")
        start = entry.raw("start_pose")
        out.append(
            SurfaceSpec(
                name=name,
                radius_m=radius,
                material=entry.string("material", material),
                start_pose=None if start is None else pose(start, entry.key("start_pose")),
            )
        )
        entry.finish()
    if len({s.name for s in out}) != len(out):
        raise PlanError(f"{table.key(key)}: each surface may appear only once")
    return out


def _forces(table: Table, key: str, rig: RigSettings, default: list[float] | None) -> list[float]:
    if not table.has(key):
        if default is None:
            raise PlanError(f"{table.key(key)}: missing; give the normal-force set-points in N")
        return default
    forces = table.numbers(key, [], "N")
    fc = rig.executor.force
    for i, f in enumerate(forces):
        where = f"{table.key(key)}[{i}]"
        if f > fc.max_force_n:
            raise PlanError(f"{where}: {f} N exceeds the force limit {fc.max_force_n} N")
        if f <= fc.contact_threshold_n:
            raise PlanError(f"{where}: {f} N is not above the contact threshold {fc.contact_threshold_n} N")
        if f == fc.max_force_n:
            raise PlanError(f"{where}: {f} N leaves no margin below the force limit {fc.max_force_n} N")
        check_target(where, f, rig.force_sensor, rig.controller)
    return forces


def _repeats(table: Table, key: str, default: int) -> int:
    repeats = table.integer(key, default)
    if repeats < 1:
        raise PlanError(f"{table.key(key)}: {repeats} must be at least 1")
    if repeats > MAX_REPEATS:
        raise PlanError(f"{table.key(key)}: {repeats} exceeds the limit of {MAX_REPEATS} repeats")
    return repeats


def _directions(table: Table) -> tuple[float, ...]:
    out: list[float] = []
    for i, item in enumerate(table.array("directions", ["primary", "oblique"])):
        where = f"{table.key('directions')}[{i}]"
        if isinstance(item, str):
            if item not in DIRECTION_SETS:
                raise PlanError(
                    f"{where}: {item!r} is not a direction set; use primary, oblique, "
                    "all, or angles in degrees"
                )
            out.extend(DIRECTION_SETS[item])
        else:
            out.append(number(item, where, "degrees") % 360.0)
    unique = tuple(dict.fromkeys(out))
    if len(unique) > MAX_DIRECTIONS:
        raise PlanError(
            f"{table.key('directions')}: {len(unique)} directions exceed the ceiling of {MAX_DIRECTIONS} "
            "(one per degree)"
        )
    return unique


def _pauses(table: Table) -> Pauses:
    values = {
        k: _duration(table, f"pause_{k}", getattr(Pauses(), k))
        for k in ("before_s", "turn_s", "between_s", "after_s")
    }
    for k, v in values.items():
        if v < 0:
            raise PlanError(f"{table.key('pause_' + k)}: {v} s must not be negative")
    return Pauses(**values)


@dataclass(frozen=True)
class _Spec:
    spec: ManeuverSpec
    key: str  # its key, for envelope errors
    profile: Profile


@dataclass(frozen=True)
class _Entry:
    index: int
    kind: str
    specs: list[_Spec]
    surfaces: list[SurfaceSpec]
    forces: list[float]
    repeats: int

    def combinations(self, surface: SurfaceSpec) -> list[tuple[_Spec, float, int]]:
        if surface.name not in {s.name for s in self.surfaces}:
            return []
        return [(spec, f, r) for spec in self.specs for f in self.forces for r in range(self.repeats)]


@dataclass(frozen=True)
class _Context:
    """Plan-level settings every entry and trial inherits."""

    name: str
    template: str
    rig: RigSettings
    surfaces: list[SurfaceSpec]
    forces: list[float]
    repeats: int
    material: str
    operator: str
    notes: str


def _entry(table: Table, index: int, ctx: _Context) -> _Entry:
    rig = ctx.rig
    raw_kind = table.string("kind", "")
    kind = KIND_ALIASES.get(raw_kind)
    if kind is None:
        raise PlanError(
            f"{table.key('kind')}: {raw_kind!r} is not a maneuver; use asterisk, pendulum or static"
        )
    lim = rig.executor.safety
    specs: list[tuple[ManeuverSpec, str]] = []
    try:
        if kind == "asterisk":
            length = positive(table.number("stroke_length_m", 0.02), table.key("stroke_length_m"), "m")
            at_most(length, table.key("stroke_length_m"), "m", MAX_STROKE_LENGTH_M, "the ceiling")
            accel = positive(table.number("accel_mps2", 0.5), table.key("accel_mps2"), "m/s²")
            directions, pauses = _directions(table), _pauses(table)
            if not table.has("speeds"):
                raise PlanError(f"{table.key('speeds')}: missing; give stroke speeds in m/s")
            for i, v in enumerate(_listed(table, "speeds", [], "m/s")):
                key = f"{table.key('speeds')}[{i}]"
                positive(v, key, "m/s")
                if v > lim.max_speed_mps:
                    raise PlanError(f"{key}: {v} m/s exceeds the speed limit {lim.max_speed_mps} m/s")
                specs.append(
                    (
                        AsteriskSpec(
                            speed_mps=v,
                            stroke_length_m=length,
                            directions_deg=directions,
                            accel_mps2=accel,
                            pauses=pauses,
                        ),
                        key,
                    )
                )
        elif kind == "pendulum":
            amplitude = positive(table.number("amplitude_rad", 0.5), table.key("amplitude_rad"), "rad")
            at_most(amplitude, table.key("amplitude_rad"), "rad", MAX_AMPLITUDE_RAD, "the ceiling")
            accel = positive(table.number("accel_radps2", 5.0), table.key("accel_radps2"), "rad/s²")
            swings, pauses = table.integer("swings", 1), _pauses(table)
            if swings < 1:
                raise PlanError(f"{table.key('swings')}: {swings} must be at least 1")
            if swings > MAX_SWINGS:  # before any profile is built: each swing is four segments
                raise PlanError(f"{table.key('swings')}: {swings} exceeds the ceiling of {MAX_SWINGS} swings")
            for i, w in enumerate(_listed(table, "angular_speeds", [1.0], "rad/s")):
                key = f"{table.key('angular_speeds')}[{i}]"
                positive(w, key, "rad/s")
                if w > lim.max_angular_speed_radps:
                    raise PlanError(
                        f"{key}: {w} rad/s exceeds the angular speed limit "
                        f"{lim.max_angular_speed_radps} rad/s"
                    )
                specs.append(
                    (
                        PendulumSpec(
                            angular_speed_radps=w,
                            amplitude_rad=amplitude,
                            swings=swings,
                            accel_radps2=accel,
                            pauses=pauses,
                        ),
                        key,
                    )
                )
        else:
            hold = positive(_duration(table, "hold_s", 3.0), table.key("hold_s"), "s")
            specs.append((StaticSpec(hold_s=hold), table.key("hold_s")))
    except ManeuverError as exc:
        if isinstance(exc, PlanError):
            raise
        raise PlanError(f"{table.path}: {exc}") from exc
    surfaces = _surfaces(table, "surfaces", ctx.material, required=False) or ctx.surfaces
    forces = _forces(table, "forces", rig, ctx.forces)
    repeats = _repeats(table, "repeats", ctx.repeats)
    table.finish()
    count = len(specs) * len(forces) * repeats * len(surfaces)
    if count > MAX_TRIALS:  # before any profile is built
        raise PlanError(f"{table.path}: {count} trials exceed the limit of {MAX_TRIALS}; split the campaign")
    built = [_Spec(spec, key, build_profile(spec)) for spec, key in specs]
    entry = _Entry(index=index, kind=kind, specs=built, surfaces=surfaces, forces=forces, repeats=repeats)
    _check_reach(table, entry, rig)
    return entry


def _listed(table: Table, key: str, default: list[float], unit: str) -> list[float]:
    """A list of set-points, each one at least a trial: refused early when it alone is too many."""
    values = table.numbers(key, default, unit)
    if len(values) > MAX_TRIALS:
        raise PlanError(f"{table.key(key)}: {len(values)} values exceed the limit of {MAX_TRIALS} trials")
    return values


def _check_reach(table: Table, entry: _Entry, rig: RigSettings) -> None:
    """Each maneuver keeps to the speed limits and ceilings and, from each known start pose, to
    the workspace (a start pose read from the arm at run time is checked then)."""
    for surface in entry.surfaces:
        start = surface.start_pose or rig.start_pose
        for spec in entry.specs:
            try:
                check_maneuver(rig.executor, spec.profile, start)
            except ManeuverError as exc:
                raise PlanError(f"{spec.key}: on {surface.name}: {exc}") from exc


def _ordered_surfaces(entries: list[_Entry]) -> list[SurfaceSpec]:
    seen: dict[str, SurfaceSpec] = {}
    for e in entries:
        for s in e.surfaces:
            seen.setdefault(s.name, s)
    return list(seen.values())


def _trial(
    ctx: _Context,
    *,
    index: int,
    surface: SurfaceSpec,
    entry: _Entry,
    spec: _Spec,
    force: float,
    repeat: int,
) -> TrialSpec:
    plan, template = ctx.name, ctx.template
    maneuver = METADATA_MANEUVER[entry.kind]
    probe = TrialSpec(
        index=index,
        name="",
        surface=surface,
        kind=entry.kind,
        maneuver=spec.spec,
        target_force_n=force,
        repeat=repeat,
        entry=entry.index,
        info=TrialInfo(trial_id="probe"),
        profile=spec.profile,
    )
    fields = {
        "plan": plan,
        "index": index,
        "surface": surface.name,
        "kind": entry.kind,
        "maneuver": maneuver,
        "speed": probe.speed_label,
        "force": f"{force:g}N",
        "repeat": repeat,
        "entry": entry.index,
    }
    name = check_name(fill(template, fields, "plan.output.name"), "plan.output.name", f"trial {index}'s name")
    maneuver_spec = probe.maneuver
    directions = maneuver_spec.directions_deg if isinstance(maneuver_spec, AsteriskSpec) else ()
    try:
        info = TrialInfo(
            trial_id=name,
            maneuver=maneuver,
            surface=surface.kind,
            surface_radius_m=surface.radius_m,
            surface_axis=surface.axis,
            material=surface.material,
            speed_mps=maneuver_spec.speed_mps if isinstance(maneuver_spec, AsteriskSpec) else None,
            angular_speed_radps=(
                maneuver_spec.angular_speed_radps if isinstance(maneuver_spec, PendulumSpec) else None
            ),
            direction_deg=directions[0] if len(directions) == 1 else None,
            target_force_n=force,
            stroke_length_m=maneuver_spec.stroke_length_m
            if isinstance(maneuver_spec, AsteriskSpec)
            else None,
            repeat=repeat,
            operator=ctx.operator,
            notes=ctx.notes,
            plan=f"{plan}:maneuvers[{entry.index}]",
        )
    except MetadataError as exc:
        raise PlanError(f"plan.output.name: trial {index}: {exc}") from exc
    return dataclasses.replace(probe, name=name, info=info)


def _unique(trials: list[TrialSpec]) -> None:
    seen: dict[str, int] = {}
    for t in trials:
        if t.name in seen:
            raise PlanError(
                f"plan.output.name: trials {seen[t.name]} and {t.index} are both named "
                f"{t.name!r}; add {{index}} or more fields to the template"
            )
        seen[t.name] = t.index
