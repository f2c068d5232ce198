"""The per-sample streams of a trial as Rerun columns, shared by the offline logger and the live view.

`log_sync_rows` takes a /sync/sample frame already passed through `labeller.label_samples` (so the
fingertip-frame speed, ω and the slip label have exactly one implementation) and sends each stream
with one `send_columns` call; `log_maneuver_rows` does the same for /maneuver/state.
`log_detector_rows` sends a live detector's answers (/detector/output). `log_styles` sends the static
series names, colours and state-lane styles once per recording.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt
import polars as pl
import rerun as rr

from labeller.augment import to_image
from labeller.config import LabelConfig
from labeller.frames import vector
from schemas.vocabulary import phase_names
from viewer import entities as ent
from viewer.columns import F64, I64, scalar_columns, state_columns, tensor_column, time_columns

#: State-lane values of the slip label: (value, display label, RGBA colour).
SLIP_STATES: Final = (
    ("static", "static", 0x43A047FF),
    ("slip-translation", "slip (translation)", 0xE53935FF),
    ("slip-rotation", "slip (rotation)", 0xFB8C00FF),
    ("slip-both", "slip (translation + rotation)", 0x8E24AAFF),
    ("no-contact", "not labelled: no contact", 0x9E9E9EFF),
    ("too-fast", "not labelled: too fast", 0x616161FF),
    ("robot-invalid", "not labelled: robot state invalid", 0x795548FF),
    ("non-finite", "not labelled: non-finite values", 0xBDBDBDFF),
)
_PHASE_COLORS: Final = {
    "idle": 0xBDBDBDFF, "approach": 0x90CAF9FF, "settle": 0x42A5F5FF, "static": 0x43A047FF,
    "slide": 0xE53935FF, "rotate": 0xFB8C00FF, "retract": 0x7E57C2FF, "abort": 0x212121FF,
}  # fmt: skip
_TAXEL_COLORS: Final = (0x1F77B4FF, 0xFF7F0EFF, 0x2CA02CFF, 0xD62728FF, 0x9467BDFF, 0x8C564BFF)


@dataclass(frozen=True, kw_only=True)
class StreamOptions:
    """What the per-sample streams include."""

    raw_counts: bool = False  # also plot the zeroed ADC counts
    label: LabelConfig = field(default_factory=LabelConfig)


@dataclass
class LaneState:
    """The last value sent on each state lane, so only changes are logged (across batches too)."""

    last: dict[str, str] = field(default_factory=dict)

    def changes(self, entity: str, values: npt.NDArray[np.str_]) -> npt.NDArray[np.intp]:
        """Indices of the rows whose value differs from the row before (or the last one sent)."""
        if values.size == 0:
            return np.zeros(0, dtype=np.intp)
        # concatenate (not assign into values' dtype) so a longer last value is not truncated
        previous = np.concatenate([np.asarray([self.last.get(entity, "")]), values[:-1]])
        self.last[entity] = str(values[-1])
        return np.flatnonzero(values != previous)


def slip_states(labelled: pl.DataFrame) -> npt.NDArray[np.str_]:
    """The slip state-lane value of every row of a `label_samples` frame."""
    status = labelled.get_column("status").cast(pl.Utf8).str.replace_all("_", "-")
    kind = labelled.get_column("slip_type").cast(pl.Utf8)
    state = (
        pl.select(
            pl.when(kind.is_null())
            .then(status)
            .when(kind == "none")
            .then(pl.lit("static"))
            .otherwise(pl.lit("slip-") + kind)
        )
        .to_series()
        .to_numpy()
    )
    return np.asarray(state, dtype=np.str_)


def _static(rec: rr.RecordingStream, entity: str, archetype: rr.AsComponents) -> None:
    rec.log(entity, archetype, static=True, strict=True)


def log_styles(
    rec: rr.RecordingStream, options: StreamOptions, *, maneuver: bool, detector: bool = False
) -> None:
    """Static names, colours and state styles of every stream."""
    taxels = [f"taxel {i}" for i in range(6)]
    _static(rec, ent.PRESSURE_KPA, rr.SeriesLines(names=taxels, colors=_TAXEL_COLORS))
    if options.raw_counts:
        _static(rec, ent.PRESSURE_COUNTS, rr.SeriesLines(names=taxels, colors=_TAXEL_COLORS))
    _static(rec, ent.SPEED, rr.SeriesLines(names="tangential speed", colors=0x1565C0FF))
    _static(rec, ent.SPEED_THRESHOLD, rr.SeriesLines(names="slip threshold", colors=0x9E9E9EFF))
    _static(rec, ent.OMEGA, rr.SeriesLines(names="ω about the normal", colors=0x6A1B9AFF))
    thresholds = rr.SeriesLines(names=["+ slip threshold", "− slip threshold"], colors=[0x9E9E9EFF] * 2)
    _static(rec, ent.OMEGA_THRESHOLD, thresholds)
    _static(rec, ent.FORCE_MEASURED, rr.SeriesLines(names="|F · n| (TCP wrench)", colors=0x2E7D32FF))
    _static(rec, ent.SLIP_SERIES, rr.SeriesLines(names="slip (1) / static (0)", colors=0xE53935FF))
    values, labels, colors = zip(*SLIP_STATES, strict=True)
    _static(rec, ent.SLIP_STATE, rr.StateConfiguration(values=values, labels=labels, colors=colors))
    if maneuver:
        _static(rec, ent.FORCE_TARGET, rr.SeriesLines(names="target", colors=0xF9A825FF))
        _static(rec, ent.FORCE_CONTROLLER, rr.SeriesLines(names="measured (controller)", colors=0x81C784FF))
        names = list(phase_names().values())
        phase_colors = [_PHASE_COLORS.get(n, 0x607D8BFF) for n in names]
        _static(rec, ent.PHASE_STATE, rr.StateConfiguration(values=names, colors=phase_colors))
    _static(rec, ent.TCP, rr.Points3D.from_fields(radii=0.004))
    if detector:
        _static(
            rec,
            ent.DETECTOR_PROBABILITY,
            rr.SeriesLines(names="detector: slip probability", colors=0x1E88E5FF),
        )
        slip = rr.SeriesLines(names="detector: slip (2 consecutive ≥ 0.5)", colors=0x212121FF, widths=2.0)
        _static(rec, ent.DETECTOR_SLIP, slip)


def log_detector_rows(
    rec: rr.RecordingStream, probability: F64, slip: F64, *, host_time_ns: I64, sample: I64
) -> dict[str, int]:
    """A detector's answers on both timelines: `sample` is the /sync/sample each answers for."""
    n = len(sample)
    if n == 0:
        return {}
    times = time_columns(host_time_ns, sample)
    rec.send_columns(ent.DETECTOR_PROBABILITY, times, scalar_columns(probability), strict=True)
    rec.send_columns(ent.DETECTOR_SLIP, times, scalar_columns(slip), strict=True)
    return {ent.DETECTOR_PROBABILITY: n, ent.DETECTOR_SLIP: n}


def pressure_source(frame: pl.DataFrame) -> tuple[str, F64]:
    """("kpa", zeroed kPa) when the frame has any finite kPa, else ("counts", zeroed counts)."""
    kpa = vector(frame, "pressure_zeroed_kpa")
    if kpa.size == 0 or np.isfinite(kpa).any():
        return "kpa", kpa
    return "counts", vector(frame, "pressure_zeroed_counts")


def log_sync_rows(
    rec: rr.RecordingStream,
    labelled: pl.DataFrame,
    options: StreamOptions,
    lanes: LaneState,
    *,
    host_time_ns: I64,
    sample: I64,
    pause: Callable[[], None] | None = None,
) -> dict[str, int]:
    """Every per-sample stream of a labelled /sync/sample frame; returns rows sent per entity.

    `pause` runs after each stream is sent (the live view yields the GIL there).
    """
    n = labelled.height
    if n == 0:
        return {}
    times = time_columns(host_time_ns, sample)
    rows: dict[str, int] = {}

    def send(entity: str, columns: object, count: int = n, index: npt.NDArray[np.intp] | None = None) -> None:
        indexes = times if index is None else time_columns(host_time_ns[index], sample[index])
        rec.send_columns(entity, indexes, columns, strict=True)  # type: ignore[arg-type]
        rows[entity] = rows.get(entity, 0) + count
        if pause is not None:
            pause()

    source, pressure = pressure_source(labelled)
    send(ent.PRESSURE_KPA if source == "kpa" else ent.PRESSURE_COUNTS, scalar_columns(pressure))
    if options.raw_counts and source == "kpa":
        send(ent.PRESSURE_COUNTS, scalar_columns(vector(labelled, "pressure_zeroed_counts")))
    send(ent.TAXELS, [tensor_column(to_image(pressure).astype(np.float32))])
    speed_mmps = 1000.0 * labelled.get_column("tangential_speed_mps").to_numpy()
    send(ent.SPEED, scalar_columns(speed_mmps))
    send(ent.OMEGA, scalar_columns(labelled.get_column("sensor_wz_radps").to_numpy()))
    send(ent.FORCE_MEASURED, scalar_columns(labelled.get_column("normal_force_n").to_numpy()))
    slip = labelled.get_column("slip").cast(pl.Float64).fill_null(np.nan).to_numpy()
    send(ent.SLIP_SERIES, scalar_columns(slip))
    states = slip_states(labelled)
    changed = lanes.changes(ent.SLIP_STATE, states)
    if changed.size:
        send(ent.SLIP_STATE, state_columns(states[changed]), changed.size, changed)
    xyz = vector(labelled, "tcp_pose")[:, :3]
    send(ent.TCP, rr.Points3D.columns(positions=xyz, colors=state_colors(states)))
    return rows


def state_colors(states: npt.NDArray[np.str_]) -> npt.NDArray[np.uint32]:
    """The RGBA colour of each row's slip state (one lookup per distinct value)."""
    colors = {value: color for value, _, color in SLIP_STATES}
    distinct, inverse = np.unique(states, return_inverse=True)
    palette = np.asarray([colors.get(str(v), 0x607D8BFF) for v in distinct], dtype=np.uint32)
    return palette[inverse.reshape(-1)]


def log_thresholds(rec: rr.RecordingStream, config: LabelConfig, host_time_ns: I64, sample: I64) -> None:
    """The slip thresholds as constant series spanning the given (first, last) rows."""
    times = time_columns(host_time_ns, sample)
    speed = np.full(len(sample), 1000.0 * config.slip_speed_mps)
    rec.send_columns(ent.SPEED_THRESHOLD, times, scalar_columns(speed), strict=True)
    omega = np.tile([config.slip_omega_radps, -config.slip_omega_radps], (len(sample), 1))
    rec.send_columns(ent.OMEGA_THRESHOLD, times, scalar_columns(omega), strict=True)


def log_maneuver_rows(
    rec: rr.RecordingStream,
    states: pl.DataFrame,
    lanes: LaneState,
    *,
    host_time_ns: I64,
    sample: I64,
) -> dict[str, int]:
    """Target and controller-measured force and the phase lane of a /maneuver/state frame."""
    n = states.height
    if n == 0:
        return {}
    times = time_columns(host_time_ns, sample)
    rows = {ent.FORCE_TARGET: n, ent.FORCE_CONTROLLER: n}
    rec.send_columns(ent.FORCE_TARGET, times, scalar_columns(_floats(states, "target_force_n")), strict=True)
    rec.send_columns(
        ent.FORCE_CONTROLLER, times, scalar_columns(_floats(states, "measured_force_n")), strict=True
    )
    values = phase_values(states.get_column("phase").to_numpy())
    changed = lanes.changes(ent.PHASE_STATE, values)
    if changed.size:
        index = time_columns(host_time_ns[changed], sample[changed])
        rec.send_columns(ent.PHASE_STATE, index, state_columns(values[changed]), strict=True)
        rows[ent.PHASE_STATE] = changed.size
    return rows


def phase_values(codes: npt.NDArray[np.generic]) -> npt.NDArray[np.str_]:
    """Phase names of ManeuverState phase codes (one lookup per distinct code)."""
    names = phase_names()
    distinct, inverse = np.unique(np.asarray(codes, dtype=np.int64), return_inverse=True)
    table = np.asarray([names.get(int(c), f"phase {c}") for c in distinct], dtype=np.str_)
    return table[inverse.reshape(-1)]


def _floats(frame: pl.DataFrame, name: str) -> F64:
    if name not in frame.columns:
        return np.full(frame.height, np.nan)
    return frame.get_column(name).cast(pl.Float64).fill_null(np.nan).to_numpy()
