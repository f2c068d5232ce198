"""Bulk logging of one trial into a `rerun.RecordingStream`: every stream with one `send_columns`.

`read_trial` loads a trial file through `schemas.trial.TrialReader` (polars frames of /sync/sample
and, when present, /maneuver/state and /detector/output); `log_trial` labels the samples with the
labeller's pure functions and logs the series, state lanes, a live detector's answers, taxel
images, the 3D TCP path over the surface and the metadata document. Nothing here loops over samples in Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import polars as pl
import rerun as rr

from labeller.config import LabelConfig
from labeller.errors import LabellerError
from labeller.frames import vector
from labeller.label import label_samples
from labeller.validity import live_channels
from schemas.errors import TrialError
from schemas.metadata import Calibration, DetectorInfo, RigInfo, SoftwareInfo, TimingReport, TrialInfo
from schemas.topics import DETECTOR_OUTPUT, MANEUVER_STATE, SYNC_SAMPLE
from schemas.trial import TrialReader
from viewer import entities as ent
from viewer.columns import F64, I64
from viewer.document import trial_markdown
from viewer.errors import TrialInputError, ViewerError
from viewer.series import (
    LaneState,
    StreamOptions,
    log_detector_rows,
    log_maneuver_rows,
    log_styles,
    log_sync_rows,
    log_thresholds,
    pressure_source,
    slip_states,
    state_colors,
)
from viewer.surfaces import SurfaceGeometry, surface_archetype, surface_geometry


@dataclass(frozen=True, kw_only=True)
class LogOptions:
    """How a trial is logged."""

    raw_counts: bool = False  # also plot the zeroed ADC counts of the six taxels
    raw: bool = False  # load the MCAP topics as Rerun's importer sees them instead (no derived streams)
    label: LabelConfig = field(default_factory=LabelConfig)
    path_points: int = 4000  # at most this many vertices in the static 3D TCP path

    def __post_init__(self) -> None:
        if self.path_points < 2:
            raise ViewerError(f"path_points must be >= 2, got {self.path_points}.")

    @property
    def streams(self) -> StreamOptions:
        return StreamOptions(raw_counts=self.raw_counts, label=self.label)


@dataclass(frozen=True, kw_only=True)
class TrialData:
    """What the viewer needs of one trial: its metadata and the two frames it plots."""

    trial: TrialInfo
    sync: pl.DataFrame
    maneuver: pl.DataFrame | None = None
    rig: RigInfo | None = None
    calibration: Calibration | None = None
    software: SoftwareInfo | None = None
    timing: TimingReport | None = None
    path: Path | None = None
    detector: pl.DataFrame | None = None  # /detector/output, when a detector ran live
    detector_info: DetectorInfo | None = None

    @property
    def has_detector(self) -> bool:
        """Whether there are answers to show (no lane for a trial without them)."""
        return self.detector is not None and self.detector.height > 0


@dataclass(frozen=True)
class LogSummary:
    """What `log_trial` sent: temporal rows per entity, the samples and the surface drawn."""

    rows: dict[str, int]
    samples: int
    slip_samples: int
    surface: SurfaceGeometry
    pressure_source: str  # "kpa" or "counts" (when a trial has no calibrated pressures)


def read_trial(path: Path | str, *, frames: bool = True) -> TrialData:
    """Load a trial file; any reason it is not a usable trial becomes a TrialInputError.

    With `frames=False` only the metadata is read (the frames are left empty).
    """
    path = Path(path)
    if not path.exists():
        raise TrialInputError(f"{path}: no such file; give the path of a trial (.mcap) file.")
    try:
        with TrialReader(path) as reader:
            if not frames:
                return TrialData(trial=reader.trial, sync=pl.DataFrame(), rig=reader.rig, path=path)
            if SYNC_SAMPLE not in reader.channels:
                topics = ", ".join(sorted(reader.channels)) or "none"
                raise TrialInputError(f"{path}: no {SYNC_SAMPLE} stream to view (topics: {topics}).")
            maneuver = reader.frame(MANEUVER_STATE) if MANEUVER_STATE in reader.channels else None
            detector = reader.frame(DETECTOR_OUTPUT) if DETECTOR_OUTPUT in reader.channels else None
            return TrialData(
                trial=reader.trial,
                sync=reader.frame(SYNC_SAMPLE),
                maneuver=maneuver,
                rig=reader.rig,
                calibration=reader.calibration,
                software=reader.software,
                timing=reader.timing,
                path=path,
                detector=detector,
                detector_info=reader.detector,
            )
    except TrialError as exc:
        raise TrialInputError(f"{str(exc).rstrip('.')}; slipkit view needs a trial file.") from exc


def check_trials(paths: list[Path]) -> None:
    """Refuse the first path that is not a readable trial (metadata only: cheap)."""
    for path in paths:
        read_trial(path, frames=False)


def label_frame(data: TrialData, config: LabelConfig) -> pl.DataFrame:
    """The /sync/sample frame with the labeller's fingertip-frame motion and slip label."""
    sensor_to_tcp = data.rig.sensor_to_tcp if data.rig is not None else (0.0,) * 6
    try:
        channels = live_channels(data.rig) if data.rig is not None else None  # dead barometers: NaN
        return label_samples(
            data.sync, sensor_to_tcp=sensor_to_tcp, config=config, pressure_channels=channels
        )
    except LabellerError as exc:
        where = data.path or data.trial.trial_id
        raise TrialInputError(f"cannot label the samples of {where}: {exc}") from exc


def sync_timelines(frame: pl.DataFrame) -> tuple[I64, I64]:
    """(host time ns, sample index) of every /sync/sample row."""
    host = frame.get_column("log_time_ns").cast(pl.Int64).to_numpy()
    if "seq" in frame.columns:
        sample = frame.get_column("seq").cast(pl.Int64).to_numpy()
    else:
        sample = np.arange(frame.height, dtype=np.int64)
    return host, sample


def maneuver_samples(sync: pl.DataFrame, states: pl.DataFrame) -> I64:
    """The sample index of each maneuver state: the last /sync/sample at or before it (host clock)."""
    _, sample = sync_timelines(sync)
    if sync.height == 0:
        return np.zeros(states.height, dtype=np.int64)
    sync_ns = sync.get_column("stamp_ns").cast(pl.Int64).to_numpy()
    order = np.argsort(sync_ns, kind="stable")
    state_ns = states.get_column("stamp_ns").cast(pl.Int64).to_numpy()
    at = np.searchsorted(sync_ns[order], state_ns, side="right") - 1
    out: I64 = sample[order][np.clip(at, 0, None)]
    return out


def log_trial(rec: rr.RecordingStream, data: TrialData, options: LogOptions | None = None) -> LogSummary:
    """Log every stream of a trial into `rec` in bulk and return what was sent."""
    options = options or LogOptions()
    labelled = label_frame(data, options.label)
    has_maneuver = data.maneuver is not None and data.maneuver.height > 0
    log_styles(rec, options.streams, maneuver=has_maneuver, detector=data.has_detector)
    source, pressure = pressure_source(labelled)
    finite = pressure[np.isfinite(pressure)]
    if finite.size:  # one colour scale for the whole trial
        span = (float(min(finite.min(), 0.0)), float(max(finite.max(), 1e-3)))
        rec.log(ent.TAXELS, rr.Tensor.from_fields(value_range=span), static=True, strict=True)
    rec.log(ent.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, strict=True)
    host, sample = sync_timelines(labelled)
    lanes = LaneState()
    rows = log_sync_rows(rec, labelled, options.streams, lanes, host_time_ns=host, sample=sample)
    if labelled.height:
        ends = np.asarray([0, labelled.height - 1])
        log_thresholds(rec, options.label, host[ends], sample[ends])
    if has_maneuver and data.maneuver is not None:
        state_host = data.maneuver.get_column("log_time_ns").cast(pl.Int64).to_numpy()
        state_sample = maneuver_samples(data.sync, data.maneuver)
        rows |= log_maneuver_rows(rec, data.maneuver, lanes, host_time_ns=state_host, sample=state_sample)
    if data.detector is not None and data.has_detector:
        rows |= _log_detector(rec, data.detector)
    surface = _log_world(rec, data, labelled, options)
    notes = [f"slip rule: {options.label.to_dict()}"]
    if source == "counts":
        notes.append("no calibrated pressures in this trial: taxels show zeroed ADC counts")
    records = (data.rig, data.calibration, data.software, data.timing, data.detector_info)
    rec.log(
        ent.TRIAL_DOCUMENT,
        rr.TextDocument(
            trial_markdown(data.trial, records, surface=surface, notes=notes), media_type="text/markdown"
        ),
        static=True,
        strict=True,
    )
    slip = int(labelled.get_column("slip").fill_null(False).sum())
    return LogSummary(
        rows=rows, samples=labelled.height, slip_samples=slip, surface=surface, pressure_source=source
    )


def _log_detector(rec: rr.RecordingStream, output: pl.DataFrame) -> dict[str, int]:
    """/detector/output at the host time and index of the sample each answer is for (its header
    stamp is that /sync/sample's)."""
    return log_detector_rows(
        rec,
        output.get_column("probability").cast(pl.Float64).to_numpy(),
        output.get_column("slip").cast(pl.Float64).to_numpy(),
        host_time_ns=output.get_column("header_stamp_ns").cast(pl.Int64).to_numpy(),
        sample=output.get_column("sync_seq").cast(pl.Int64).to_numpy(),
    )


def _log_world(
    rec: rr.RecordingStream, data: TrialData, labelled: pl.DataFrame, options: LogOptions
) -> SurfaceGeometry:
    """The surface and the whole TCP path (static), coloured by slip state."""
    xyz = vector(labelled, "tcp_pose")[:, :3]
    contact = labelled.get_column("normal_force_n").to_numpy() >= options.label.contact_force_n
    configuration = data.software.configuration if data.software is not None else None
    surface = surface_geometry(data.trial, configuration=configuration, tcp_xyz_m=xyz, in_contact=contact)
    rec.log(ent.SURFACE, surface_archetype(surface), static=True, strict=True)
    finite = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    if finite.size < 2:
        return surface
    keep = finite[np.linspace(0, finite.size - 1, min(finite.size, options.path_points)).astype(np.intp)]
    strips, colors = _segments(xyz[keep], slip_states(labelled)[keep])
    rec.log(ent.TCP_PATH, rr.LineStrips3D(strips, colors=colors, radii=0.0015), static=True, strict=True)
    return surface


def _segments(points: F64, states: npt.NDArray[np.str_]) -> tuple[list[F64], npt.NDArray[np.uint32]]:
    """The path cut where the slip state changes; each piece ends where the next begins."""
    cuts = np.flatnonzero(states[1:] != states[:-1]) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts + 1, [len(points)]]).clip(max=len(points))
    strips = [points[a:b] for a, b in zip(starts, ends, strict=True) if b - a >= 2]
    kept = [a for a, b in zip(starts, ends, strict=True) if b - a >= 2]
    return strips, state_colors(states[np.asarray(kept, dtype=np.intp)])
