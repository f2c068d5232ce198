"""Typed, validated metadata records of a trial: `trial`, `rig`, `calibration`, `software`, `timing`,
`contact`, `detector`, `review`.

Each record is stored as an MCAP metadata record whose values are the JSON encoding of each field,
so any MCAP tool shows them as readable key/value pairs and they load back as the same dataclass.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self, Union, get_args, get_origin, get_type_hints

from schemas.errors import MetadataError
from schemas.vocabulary import CYLINDER_AXES, SURFACE_KINDS

MANEUVERS = ("static", "translation", "rotation", "asterisk", "pendulum", "imported", "free")


def _finite(name: str, value: float | None) -> None:
    if value is not None and not math.isfinite(value):
        raise MetadataError(f"{name} must be finite, got {value!r}")


# -- the JSON values of a record checked against the field types ---------------------------------
# A file is user data: a value of the wrong type (`calibration.barometers = 5`, a dict as trial
# id) must be refused here with its name, not fail later deep inside a command.


def _shown(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, default=repr)
    return text if len(text) <= 60 else text[:57] + "..."


def _describe(hint: Any, plural: bool = False) -> str:
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        parts = [_describe(a, plural) for a in args if a is not type(None)]
        return " or ".join(parts) + (" or null" if type(None) in args else "")
    if origin is tuple:
        return f"a list of {_describe(args[0], plural=True)}"
    if origin is dict:
        return "objects" if plural else "an object"
    if dataclasses.is_dataclass(hint):
        fields = ", ".join(f.name for f in dataclasses.fields(hint) if _required(f))
        return f"objects with {fields}" if plural else f"an object with {fields}"
    names = {str: ("a string", "strings"), bool: ("true or false", "booleans")}
    names |= {int: ("an integer", "integers"), float: ("a number", "numbers")}
    return names[hint][plural] if hint in names else str(hint)


def _conform(value: Any, hint: Any, where: str) -> Any:
    """`value` (decoded JSON) as the field type `hint`, lists as tuples; MetadataError if it is not."""
    origin, args = get_origin(hint), get_args(hint)
    if hint is Any:
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in (a for a in args if a is not type(None)):
            try:
                return _conform(value, arg, where)
            except MetadataError:
                continue
    elif origin is tuple and isinstance(value, list | tuple):
        return tuple(_conform(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    elif origin is dict and isinstance(value, dict):
        return {k: _conform(v, args[1], f"{where}.{k}") for k, v in value.items()}
    elif dataclasses.is_dataclass(hint) and isinstance(hint, type) and isinstance(value, dict):
        return hint(**_conform_fields(hint, value, where))
    elif _is_primitive(value, hint):
        return value
    raise MetadataError(f"{where} must be {_describe(hint)}, got {_shown(value)}")


def _is_primitive(value: Any, hint: Any) -> bool:
    if isinstance(value, bool):  # JSON true is not a number here
        return hint is bool
    if hint is float:
        return isinstance(value, int | float)
    return hint in (int, str) and isinstance(value, hint)


_FIELD_TYPES: dict[type, dict[str, Any]] = {}


def _field_types(cls: type) -> dict[str, Any]:
    """Field name -> resolved type of a dataclass (cached: the annotations are strings)."""
    if cls not in _FIELD_TYPES:
        hints = get_type_hints(cls)
        _FIELD_TYPES[cls] = {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return _FIELD_TYPES[cls]


def _conform_fields(cls: type, values: dict[str, Any], where: str) -> dict[str, Any]:
    """The known keys of `values`, each checked against its field's type (unknown keys: newer writers)."""
    hints = _field_types(cls)
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in values and _required(f)]
    if missing:
        raise MetadataError(f"{where} lacks {', '.join(missing)}")
    return {k: _conform(v, hints[k], f"{where}.{k}") for k, v in values.items() if k in hints}


def _required(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


@dataclass(frozen=True, kw_only=True)
class MetadataRecord:
    """Base of the metadata dataclasses: JSON-per-field encoding and validation."""

    record_name: ClassVar[str] = ""

    def to_record(self) -> dict[str, str]:
        """The MCAP metadata map: each field's JSON encoding."""
        return {f.name: json.dumps(getattr(self, f.name), sort_keys=True) for f in dataclasses.fields(self)}

    @classmethod
    def from_record(cls, record: dict[str, str]) -> Self:
        """Rebuild from an MCAP metadata map; unknown keys are ignored (newer writers).

        Every value is checked against its field's type: MetadataError names the first wrong one.
        """
        values: dict[str, Any] = {}
        for key, raw in record.items():
            if key not in _field_types(cls):
                continue
            try:
                values[key] = json.loads(raw)
            except (json.JSONDecodeError, RecursionError) as exc:
                raise MetadataError(f"{cls.record_name}.{key}: not JSON: {raw[:40]!r}") from exc
        kwargs = _conform_fields(cls, values, cls.record_name)
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, MetadataError):
                raise
            raise MetadataError(f"{cls.record_name}: {exc}") from exc


@dataclass(frozen=True, kw_only=True)
class TrialInfo(MetadataRecord):
    """What was done in this trial."""

    record_name: ClassVar[str] = "trial"
    trial_id: str
    maneuver: str = "free"
    surface: str = "planar"
    surface_radius_m: float | None = None
    surface_axis: str | None = None
    material: str = "plastic"
    speed_mps: float | None = None
    angular_speed_radps: float | None = None
    direction_deg: float | None = None
    target_force_n: float | None = None
    stroke_length_m: float | None = None
    repeat: int = 0
    operator: str = ""
    notes: str = ""
    started_at: str = ""  # ISO 8601 wall-clock time of the start
    source: str = "recorded"  # "recorded", "simulated" or "imported"
    imported_from: str = ""  # for imported trials: the source bag(s)
    plan: str = ""  # campaign plan name and entry, when run from a plan

    def __post_init__(self) -> None:
        if not self.trial_id or "/" in self.trial_id:
            raise MetadataError(f"trial.trial_id must be a non-empty name without '/', got {self.trial_id!r}")
        if self.maneuver not in MANEUVERS:
            raise MetadataError(
                f"trial.maneuver must be one of {', '.join(MANEUVERS)}, got {self.maneuver!r}"
            )
        if self.surface not in SURFACE_KINDS:
            raise MetadataError(
                f"trial.surface must be one of {', '.join(SURFACE_KINDS)}, got {self.surface!r}"
            )
        if self.surface == "cylinder" and self.surface_axis not in CYLINDER_AXES:
            raise MetadataError(
                f"trial.surface_axis must be x or y for a cylinder, got {self.surface_axis!r}"
            )
        if self.surface != "planar" and (self.surface_radius_m is None or self.surface_radius_m <= 0):
            raise MetadataError(f"trial.surface_radius_m must be > 0 for a {self.surface}")
        for name in (
            "surface_radius_m",
            "speed_mps",
            "angular_speed_radps",
            "direction_deg",
            "target_force_n",
            "stroke_length_m",
        ):
            _finite(f"trial.{name}", getattr(self, name))
        if self.target_force_n is not None and self.target_force_n < 0:
            raise MetadataError(f"trial.target_force_n must be >= 0, got {self.target_force_n}")

    @property
    def curvature_label(self) -> str:
        """planar, sphere, cylinder-x or cylinder-y: the condition used by the labeller."""
        return f"cylinder-{self.surface_axis}" if self.surface == "cylinder" else self.surface


@dataclass(frozen=True, kw_only=True)
class RigInfo(MetadataRecord):
    """The hardware (or simulated hardware) the trial was recorded on."""

    record_name: ClassVar[str] = "rig"
    takktile_url: str = ""
    takktile_serial: str = ""
    takktile_firmware: str = ""
    alive_map: tuple[int, ...] = (0,) * 8  # per row, bitmask of alive columns (bit c = column c)
    unit: int = 0  # the row feeding /sync/sample
    robot_url: str = ""
    controller_version: str = ""
    rtde_frequency_hz: float = 0.0
    tcp_offset: tuple[float, ...] = (0.0,) * 6  # x y z rx ry rz of the TCP in the flange frame
    sensor_to_tcp: tuple[float, ...] = (0.0,) * 6  # pose of the sensor frame in the TCP frame
    force_source: str = "tcp"  # "tcp" (controller) or a wrist sensor name
    force_url: str = ""  # the wrist sensor's URL (ft300+serial://PORT, ft300+urcap://HOST)
    force_sensor: str = ""  # what it said at connect (firmware, serial number), if anything
    force_mount_rotation: tuple[float, ...] = ()  # sensor axes in the TCP frame (rotation vector)
    force_tip_m: tuple[float, ...] = ()  # the fingertip in the sensor frame [m]
    force_tool_mass_kg: float = 0.0  # the weight removed at each orientation (0: the tare alone)
    force_tool_cog_m: tuple[float, ...] = ()  # its centre of mass in the sensor frame [m]
    # subtracted from each TakkTile frame's receive time to get its sample time (0: none)
    takktile_sample_delay_ns: int = 0
    frame_rate_hz: float = 100.0

    def __post_init__(self) -> None:
        if len(self.alive_map) != 8 or any(not 0 <= m < 64 for m in self.alive_map):
            raise MetadataError(f"rig.alive_map must be 8 bitmasks of 6 bits, got {self.alive_map!r}")
        if not 0 <= self.unit < 8:
            raise MetadataError(f"rig.unit must be a row 0..7, got {self.unit}")
        for name in ("tcp_offset", "sensor_to_tcp"):
            value = getattr(self, name)
            if len(value) != 6 or not all(math.isfinite(v) for v in value):
                raise MetadataError(f"rig.{name} must be 6 finite numbers, got {value!r}")
        if not (math.isfinite(self.frame_rate_hz) and self.frame_rate_hz > 0):
            raise MetadataError(f"rig.frame_rate_hz must be a finite number > 0, got {self.frame_rate_hz}")
        _finite("rig.rtde_frequency_hz", self.rtde_frequency_hz)

    @property
    def alive(self) -> list[tuple[int, int]]:
        """Alive (row, column) pairs in row-major order: the order of the raw stream's arrays."""
        return [(r, c) for r in range(8) for c in range(6) if self.alive_map[r] >> c & 1]


@dataclass(frozen=True, kw_only=True)
class BarometerCalibration:
    """One MPL115A2's coefficients (decoded) and its tare."""

    row: int
    column: int
    a0: float
    b1: float
    b2: float
    c12: float
    zero_kpa: float = 0.0
    zero_adc: int = 0
    # (row, column) whose coefficients the board returned for this barometer, when the
    # firmware's uint8 coefficient buffer overwrote its own (docs/hardware.md §1); None: its own
    coefficients_of: tuple[int, int] | None = None
    # the standard deviation of its Padc over the tare's frames (None: not measured)
    zero_noise_counts: float | None = None

    def __post_init__(self) -> None:
        if not (0 <= self.row < 8 and 0 <= self.column < 6):
            raise MetadataError(
                f"calibration: a barometer at row {self.row}, column {self.column}; rows are 0..7, "
                "columns 0..5"
            )
        for name in ("a0", "b1", "b2", "c12", "zero_kpa", "zero_noise_counts"):
            _finite(f"calibration.barometers.{name}", getattr(self, name))


@dataclass(frozen=True, kw_only=True)
class Calibration(MetadataRecord):
    """Per-barometer compensation coefficients and zero offsets, row-major like the raw stream."""

    record_name: ClassVar[str] = "calibration"
    barometers: tuple[BarometerCalibration, ...] = ()
    legacy_fold: bool = False
    unwrap: bool = False

    def to_record(self) -> dict[str, str]:
        return {
            "barometers": json.dumps([dataclasses.asdict(b) for b in self.barometers]),
            "legacy_fold": json.dumps(self.legacy_fold),
            "unwrap": json.dumps(self.unwrap),
        }


@dataclass(frozen=True, kw_only=True)
class SoftwareInfo(MetadataRecord):
    """What wrote the file."""

    record_name: ClassVar[str] = "software"
    slipkit_version: str
    git_revision: str = ""
    python: str = ""
    configuration: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class TimingReport(MetadataRecord):
    """The recording loop's timing report, written at finish."""

    record_name: ClassVar[str] = "timing"
    duration_s: float = 0.0
    samples: int = 0
    effective_rate_hz: float = 0.0
    overruns: int = 0
    late_ticks: int = 0  # loop ticks that started after their deadline
    interval_error_p50_ns: int = 0
    interval_error_p99_ns: int = 0
    skew_p50_ns: int = 0
    skew_p99_ns: int = 0
    dropped: dict[str, int] = field(default_factory=dict)  # per stream
    gaps: dict[str, int] = field(default_factory=dict)  # per stream
    missed: dict[str, int] = field(default_factory=dict)  # never delivered (timing gaps), per stream
    reconnects: dict[str, int] = field(default_factory=dict)
    stage_p99_ns: dict[str, int] = field(default_factory=dict)
    stream_rate_hz: dict[str, float] = field(default_factory=dict)


# -- issue 14: how a trial's contact is decided ---------------------------------------------------
#: `contact.rule` values: the zeroed force and the barometers, or the barometers alone.
CONTACT_RULES = ("force_and_barometers", "barometers")


@dataclass(frozen=True, kw_only=True)
class ContactInfo(MetadataRecord):
    """How the trial's contact is decided, written at start (docs/trial-format.md, "The contact
    record"): with `force_zeroed`, the force source was zeroed at rest, out of contact, before the
    trial's first sample, and `offset` is the reading that zeroing removed."""

    record_name: ClassVar[str] = "contact"
    rule: str  # one of CONTACT_RULES
    force_zeroed: bool = False
    zeroed_stamp_ns: int = 0  # host monotonic ns of the zeroing: the clock of /sync/sample stamp_ns
    zeroed_at: str = ""  # ISO 8601 wall-clock time of the zeroing
    zeroed_by: str = ""  # what zeroed it, e.g. "executor: zeroFtSensor at the start pose"
    offset: tuple[float, ...] = ()  # the removed reading: mean Fx Fy Fz Tx Ty Tz at rest (base, N, N·m)
    offset_normal_n: float = 0.0  # its component along the fingertip's normal (pressing: positive)
    rest_spread_n: float = 0.0  # standard deviation of the normal force over the rest readings
    rest_readings: int = 0  # readings the offset is the mean of
    # The wrist sensor's tare (force source ft300): its bias in the sensor frame, with the tool's
    # weight at the tare's orientation taken out, and each component's spread over the readings.
    tare_bias: tuple[float, ...] = ()
    tare_spread: tuple[float, ...] = ()
    note: str = ""  # the rule in words, as `slipkit record` and `slipkit run` state it

    def __post_init__(self) -> None:
        if self.rule not in CONTACT_RULES:
            raise MetadataError(f"contact.rule must be one of {', '.join(CONTACT_RULES)}, got {self.rule!r}")
        if self.force_zeroed != (self.rule == "force_and_barometers"):
            raise MetadataError(
                f"contact.rule {self.rule!r} needs force_zeroed {str(self.rule != 'barometers').lower()}"
            )
        if self.force_zeroed and self.zeroed_stamp_ns <= 0:
            raise MetadataError(f"contact.zeroed_stamp_ns must be > 0, got {self.zeroed_stamp_ns}")
        if self.offset and (len(self.offset) != 6 or not all(math.isfinite(v) for v in self.offset)):
            raise MetadataError(f"contact.offset must be 6 finite numbers, got {self.offset!r}")
        for name in ("offset_normal_n", "rest_spread_n"):
            _finite(f"contact.{name}", getattr(self, name))


# -- end of issue 14 --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class DetectorInfo(MetadataRecord):
    """The slip detector that ran live beside the recording (`slipkit record --detector`): whose
    answers `/detector/output` holds, on which windows, and under which detection rule."""

    record_name: ClassVar[str] = "detector"
    name: str  # "psd", "tcn", or a plug-in's `module:attribute`
    model_path: str = ""  # "" for a detector without a model file
    model_sha256: str = ""
    details: dict[str, str] = field(default_factory=dict)  # the detector's own (threshold, parameters)
    window: int = 0  # samples per window; the first output is at the window-th sample
    channels: tuple[int, ...] = ()  # the /sync/sample pressure_zeroed_counts channels it reads
    rate_hz: float = 0.0  # the sample rate its model expects
    rule: str = ""  # how `slip` follows from the probabilities, in words
    runner: str = ""  # where predict ran (a child process: it never holds up the recording loop)

    def __post_init__(self) -> None:
        if not self.name:
            raise MetadataError("detector.name must not be empty")
        if self.window < 0:
            raise MetadataError(f"detector.window must be >= 0, got {self.window}")
        _finite("detector.rate_hz", self.rate_hz)


#: `review.verdict` values: the operator kept the trial, or marked it bad (exports skip it).
VERDICTS = ("good", "bad")


@dataclass(frozen=True, kw_only=True)
class Review(MetadataRecord):
    """The operator's verdict on a finished trial (`slipkit mark`, `schemas.review.mark_trial`):
    a `bad` trial does not count as recorded in its campaign and exports leave it out."""

    record_name: ClassVar[str] = "review"
    verdict: str  # one of VERDICTS
    note: str = ""  # why, in the operator's words (may be empty)
    marked_at: str = ""  # ISO 8601 UTC wall-clock time of the marking, in seconds
    marked_by: str = ""  # the user name that marked it ("" when unknown)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise MetadataError(f"review.verdict must be one of {', '.join(VERDICTS)}, got {self.verdict!r}")

    @property
    def bad(self) -> bool:
        """Whether the trial is marked bad."""
        return self.verdict == "bad"


_RECORDS = (TrialInfo, RigInfo, Calibration, SoftwareInfo, TimingReport, ContactInfo, DetectorInfo, Review)
METADATA_TYPES: dict[str, type[MetadataRecord]] = {cls.record_name: cls for cls in _RECORDS}
