"""The import pipeline: legacy bag(s) → slipkit trial file(s), through the live recorder's loop.

    bag(s) ─ reader ─ mapping ─ columns ─┬─ BagTakkTile ─┐
                                         └─ BagRobot ────┴─ RecordingSession.replay() ─ trial.mcap

Everything that can be checked (readable bags, known types, a velocity source, free output names)
is checked before the first trial is written. Each trial is replayed on a `VirtualClock` through
the same `StreamHandler`s, `SyncLoop` and `TrialSink` as a live recording, so it has exactly the
structure of a recorded one; its `trial` record says `source="imported"` and names the bag(s).
Times: the bag's ROS time (header stamps, else receive times) serves as the host clock, and the
MCAP log times are those same instants (the writer's wall-clock anchor equals its monotonic one).
"""

from __future__ import annotations

import logging
import multiprocessing
import re
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from recorder.bagimport.columns import (
    VELOCITY_FRAMES,
    RobotColumns,
    TactileColumns,
    VelocityFrame,
    robot_columns,
    tactile_columns,
)
from recorder.bagimport.errors import BagImportError, MissingTopicError
from recorder.bagimport.mapping import STREAMS, Stream, StreamMap, resolve_streams
from recorder.bagimport.reader import BagFile
from recorder.bagimport.replay import BagRobot, BagTakkTile, imported_frames, robot_samples
from recorder.bagimport.series import Series, check_fields, read_series
from recorder.channels import COLUMNS, ROWS
from recorder.clock import VirtualClock
from recorder.errors import RecorderConfigError
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.sources import TakkTileInfo
from recorder.sync import SYNC_MODES, SyncConfig, SyncMode
from schemas.metadata import Calibration, RigInfo, SoftwareInfo, TrialInfo
from schemas.trial import TrialWriter, partial_path
from schemas.version import slipkit_version
from schemas.vocabulary import CYLINDER_AXES, STANDARD_RADIUS_M, SURFACE_KINDS

log = logging.getLogger(__name__)

TrialPer = Literal["bag", "segment"]
TRIAL_PER: tuple[TrialPer, ...] = ("bag", "segment")
#: The prior rig's surfaces (docs/hardware.md §4): sphere r = 1.5 in, cylinder r = 2 in.
ROBOT_MARGIN_NS = 500_000_000  # robot data kept around a segment, for interpolation brackets


class ImportProgress(Protocol):
    """Where the importer reports progress (the CLI draws a bar)."""

    def phase(self, label: str, total: int) -> None:
        """A new phase of `total` steps begins."""
        ...

    def advance(self, n: int) -> None:
        """`n` more steps of the current phase are done."""
        ...


@dataclass(frozen=True, kw_only=True)
class ImportOptions:
    """How bags become trials."""

    out_dir: Path
    overrides: Mapping[Stream, str | None] = field(default_factory=dict)  # --map STREAM=TOPIC
    trial_per: TrialPer = "bag"
    join: bool = False  # all bags are one recording (split files, or tactile and robot apart)
    gap_s: float = 1.0  # --trial-per segment: a tactile gap longer than this starts a trial
    velocity_frame: VelocityFrame = "base"
    sync_mode: SyncMode = "interpolate"
    unit: int = 0  # the board row whose 6 columns feed /sync/sample
    surface: str = "planar"
    surface_radius_m: float | None = None
    surface_axis: str | None = None
    material: str = "unknown"
    operator: str = ""
    notes: str = ""
    git_revision: str = ""

    def __post_init__(self) -> None:
        if self.trial_per not in TRIAL_PER:
            raise RecorderConfigError(f"--trial-per must be bag or segment, got {self.trial_per!r}")
        if not self.gap_s > 0:
            raise RecorderConfigError(f"--gap-s must be > 0 s, got {self.gap_s}")
        if self.velocity_frame not in VELOCITY_FRAMES:
            raise RecorderConfigError(f"--velocity-frame must be base or sensor, got {self.velocity_frame!r}")
        if self.sync_mode not in SYNC_MODES:
            raise RecorderConfigError(f"--sync must be interpolate or last, got {self.sync_mode!r}")
        if not 0 <= self.unit < ROWS:
            raise RecorderConfigError(f"--unit must be a row 0..7, got {self.unit}")
        if self.surface not in SURFACE_KINDS:
            raise RecorderConfigError(
                f"--surface must be one of {', '.join(SURFACE_KINDS)}, got {self.surface!r}"
            )
        if self.surface == "cylinder" and self.surface_axis not in CYLINDER_AXES:
            raise RecorderConfigError("--surface cylinder needs --surface-axis x or y")
        if self.surface_radius_m is not None and not self.surface_radius_m > 0:
            raise RecorderConfigError(f"--surface-radius-m must be > 0 m, got {self.surface_radius_m}")
        bad = set(self.overrides) - set(STREAMS)
        if bad:
            raise RecorderConfigError(f"unknown stream(s) in the mapping: {', '.join(sorted(bad))}")

    @property
    def radius_m(self) -> float | None:
        if self.surface == "planar":
            return None
        return self.surface_radius_m or STANDARD_RADIUS_M[self.surface]


@dataclass(frozen=True, kw_only=True)
class ImportedTrial:
    """One trial written by the importer."""

    path: Path
    bags: tuple[Path, ...]
    samples: int  # /sync/sample messages
    duration_s: float  # first to last tactile frame
    streams: StreamMap
    messages: dict[str, int]
    notes: tuple[str, ...]


@dataclass
class _Recording:
    """One recording to import: its bags, mapping and decoded columns."""

    bags: tuple[Path, ...]
    name: str
    kind: str
    streams: StreamMap
    series: dict[Stream, Series]
    tactile: TactileColumns
    robot: RobotColumns
    layouts: dict[str, dict[str, str]]
    segments: list[tuple[int, int]] = field(default_factory=list)

    def trial_id(self, k: int) -> str:
        return self.name if len(self.segments) == 1 else f"{self.name}-seg{k + 1:02d}"


# -- public API ------------------------------------------------------------------------------
def import_bags(
    paths: Sequence[Path | str],
    options: ImportOptions,
    progress: ImportProgress | None = None,
    *,
    jobs: int = 1,
) -> list[ImportedTrial]:
    """Import every bag (or all together with `join`) into trials under `options.out_dir`.

    Every bag is opened and its mapping checked before anything is written. With `jobs > 1`
    recordings are imported in that many worker processes (progress then advances per bag).
    """
    if not paths:
        raise BagImportError("no bag given")
    if jobs < 1:
        raise RecorderConfigError(f"--jobs must be >= 1, got {jobs}")
    out_dir = Path(options.out_dir)
    if not out_dir.is_dir():
        raise BagImportError(f"output directory {out_dir} does not exist")
    groups = [tuple(Path(p) for p in paths)] if options.join else [(Path(p),) for p in paths]
    if len(groups) > 1:  # one recording is checked as it loads (opening a bag reads its index)
        for group in groups:
            check_group(group, options)
    _check_names(groups, out_dir)
    if jobs == 1 or len(groups) == 1:
        return [trial for group in groups for trial in import_group(group, options, progress)]
    return _import_parallel(groups, options, progress, jobs)


def check_group(group: Sequence[Path], options: ImportOptions) -> StreamMap:
    """Open the bags of one recording and check its mapping and field layouts (reads no data)."""
    with ExitStack() as stack:
        bags = [stack.enter_context(BagFile(p)) for p in group]
        streams = resolve_streams(_topics(bags), options.overrides, source=_label(group))
        for bag in bags:
            check_fields(bag, streams)
    return streams


def import_group(
    group: Sequence[Path], options: ImportOptions, progress: ImportProgress | None = None
) -> list[ImportedTrial]:
    """Import one recording (one bag, or the joined bags) into one trial per segment."""
    recording = _load(tuple(group), options, progress)
    _check_targets(recording, Path(options.out_dir))
    return [_write_trial(recording, k, options, progress) for k in range(len(recording.segments))]


def trial_name(path: Path) -> str:
    """A trial id from a bag's file or directory name (characters outside [A-Za-z0-9._-] → _)."""
    stem = path.name
    for suffix in (".bag", ".mcap", ".db3"):
        stem = stem.removesuffix(suffix)
    return re.sub(r"[^A-Za-z0-9._-]", "_", stem) or "imported"


def split_segments(stamps_ns: np.ndarray[Any, Any], gap_ns: int) -> list[tuple[int, int]]:
    """[lo, hi) index ranges separated by intervals longer than `gap_ns`."""
    if stamps_ns.size == 0:
        return []
    cuts = (np.flatnonzero(np.diff(stamps_ns) > gap_ns) + 1).tolist()
    bounds = [0, *cuts, int(stamps_ns.size)]
    return [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]


def _import_parallel(
    groups: Sequence[tuple[Path, ...]], options: ImportOptions, progress: ImportProgress | None, jobs: int
) -> list[ImportedTrial]:
    if progress is not None:
        progress.phase(f"importing {len(groups)} recordings with {jobs} processes", len(groups))
    results: dict[int, list[ImportedTrial]] = {}
    # forkserver: workers never inherit the parent's threads (rich's refresh, writer timers)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__])  # workers fork with numpy, rosbags, mcap imported
    with ProcessPoolExecutor(max_workers=min(jobs, len(groups)), mp_context=context) as pool:
        futures = {pool.submit(import_group, group, options): i for i, group in enumerate(groups)}
        try:
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                if progress is not None:
                    progress.advance(1)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return [trial for i in range(len(groups)) for trial in results[i]]


# -- loading ---------------------------------------------------------------------------------
def _label(group: Sequence[Path]) -> str:
    return str(group[0]) if len(group) == 1 else f"{group[0]} (+{len(group) - 1} more)"


def _topics(bags: Sequence[BagFile]) -> dict[str, str]:
    topics: dict[str, str] = {}
    for bag in bags:
        for name, info in bag.topics.items():
            topics.setdefault(name, info.msgtype)
    return topics


def _load(group: tuple[Path, ...], options: ImportOptions, progress: ImportProgress | None) -> _Recording:
    label = _label(group)
    with ExitStack() as stack:
        bags = [stack.enter_context(BagFile(p)) for p in group]
        kinds = {b.kind for b in bags}
        streams = resolve_streams(_topics(bags), options.overrides, source=label)
        for bag in bags:
            check_fields(bag, streams)
        wanted = set(streams.topics())
        total = sum(info.count for bag in bags for name, info in bag.topics.items() if name in wanted)
        if progress is not None:
            progress.phase(f"reading {trial_name(group[0])}", total)
        series = read_series(bags, streams, progress.advance if progress is not None else None)
        layouts = _layouts(bags, streams, series)
    tactile_stream: Stream = "pressure" if streams.pressure is not None else "raw"
    if len(series[tactile_stream]) == 0:
        raise MissingTopicError(f"{label}: {series[tactile_stream].topic} holds no tactile messages")
    tactile = tactile_columns(series.get("raw"), series.get("pressure"))
    if tactile.width > ROWS * COLUMNS:
        raise BagImportError(
            f"{label}: {tactile.width} barometers per frame; a board has at most {ROWS * COLUMNS}"
        )
    robot = robot_columns(
        series["velocity"], series.get("pose"), series.get("wrench"), velocity_frame=options.velocity_frame
    )
    recording = _Recording(
        bags=group,
        name=trial_name(group[0]),
        kind="+".join(sorted(kinds)),
        streams=streams,
        series=series,
        tactile=tactile,
        robot=robot,
        layouts=layouts,
    )
    if options.trial_per == "segment":
        recording.segments = split_segments(tactile.stamp_ns, round(options.gap_s * 1e9))
    else:
        recording.segments = [(0, len(tactile))]
    return recording


def _layouts(
    bags: Sequence[BagFile], streams: StreamMap, series: Mapping[Stream, Series]
) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for stream in STREAMS:
        topic = streams.topic(stream)
        if topic is None:
            continue
        msgtype = next((b.topics[topic].msgtype for b in bags if topic in b.topics), "")
        s = series.get(stream)
        out[stream] = {
            "topic": topic,
            "type": msgtype,
            "chosen": streams.reasons.get(stream, ""),
            "stamps": "header" if s is not None and s.from_header else "bag receive time",
            "messages": str(len(s) if s is not None else 0),
        }
    return out


def _check_names(groups: Sequence[tuple[Path, ...]], out_dir: Path) -> None:
    """Refuse two recordings with one trial name, or a trial that exists (segment names later)."""
    seen: dict[str, Path] = {}
    for group in groups:
        name = trial_name(group[0])
        if name in seen:
            raise BagImportError(
                f"{seen[name]} and {group[0]} would both become trial {name}; import them separately"
            )
        seen[name] = group[0]
        _refuse_existing(out_dir / f"{name}.mcap")


def _check_targets(recording: _Recording, out_dir: Path) -> None:
    for k in range(len(recording.segments)):
        _refuse_existing(out_dir / f"{recording.trial_id(k)}.mcap")


def _refuse_existing(path: Path) -> None:
    if path.exists() or partial_path(path).exists():
        raise BagImportError(f"{path} already exists; refusing to overwrite a trial")


# -- writing ---------------------------------------------------------------------------------
class _PairedClock:
    """Monotonic time for the writer's flush timer, and a wall clock equal to it at the anchor.

    TrialWriter anchors wall = wall_ns() and mono = monotonic_ns() at open and maps every stamp
    with wall = anchor_wall + (stamp - anchor_mono); returning the last monotonic reading as the
    wall time makes that map the identity, so MCAP log times are the bag's own times.
    """

    def __init__(self) -> None:
        self._last = time.monotonic_ns()

    def monotonic_ns(self) -> int:
        self._last = time.monotonic_ns()
        return self._last

    def wall_ns(self) -> int:
        return self._last


def _rate_hz(stamps_ns: np.ndarray[Any, Any], fallback: float) -> float:
    if stamps_ns.size < 2:
        return fallback
    step = float(np.median(np.diff(stamps_ns)))
    return round(1e9 / step, 1) if step > 0 else fallback


def _alive_map(width: int) -> tuple[int, ...]:
    rows = [0] * ROWS
    for i in range(width):
        rows[i // COLUMNS] |= 1 << (i % COLUMNS)
    return tuple(rows)


def _write_trial(
    recording: _Recording, k: int, options: ImportOptions, progress: ImportProgress | None
) -> ImportedTrial:
    lo, hi = recording.segments[k]
    tactile = recording.tactile.take(lo, hi)
    t_first, t_last = int(tactile.stamp_ns[0]), int(tactile.stamp_ns[-1])
    robot = recording.robot
    if len(recording.segments) > 1:
        robot = robot.between(t_first - ROBOT_MARGIN_NS, t_last + ROBOT_MARGIN_NS)
    rate = _rate_hz(recording.tactile.stamp_ns, 100.0)
    robot_rate = _rate_hz(recording.robot.sample_ns, 0.0)
    notes = _notes(recording, k, tactile, robot, options)
    trial = TrialInfo(
        trial_id=recording.trial_id(k),
        maneuver="imported",
        surface=options.surface,
        surface_radius_m=options.radius_m,
        surface_axis=options.surface_axis if options.surface == "cylinder" else None,
        material=options.material,
        operator=options.operator,
        notes="; ".join(notes),
        started_at=_iso(t_first),
        source="imported",
        imported_from=", ".join(str(p) for p in recording.bags),
    )
    streams = recording.streams
    alive_map = _alive_map(tactile.width)
    bag_url = f"bag://{recording.bags[0].resolve()}"
    rig = RigInfo(
        takktile_url=f"{bag_url}#{streams.tactile}",
        alive_map=alive_map,
        unit=options.unit,
        robot_url=f"{bag_url}#{streams.velocity}",
        rtde_frequency_hz=robot_rate,
        force_source=f"bag:{streams.wrench}" if streams.wrench else "none",
        frame_rate_hz=rate,
    )
    software = _software(recording, k, options, rate)
    path = Path(options.out_dir) / f"{trial.trial_id}.mcap"
    clock = _PairedClock()
    writer = TrialWriter(
        path,
        trial=trial,
        rig=rig,
        calibration=Calibration(),
        software=software,
        monotonic_ns=clock.monotonic_ns,
        wall_ns=clock.wall_ns,
    )
    advance = progress.advance if progress is not None else None
    if progress is not None:
        progress.phase(f"replaying {trial.trial_id}", len(tactile))
    takktile = BagTakkTile(
        imported_frames(tactile),
        info=TakkTileInfo(url=rig.takktile_url, alive_map=alive_map, frame_rate_hz=rate),
        calibration=Calibration(),
        progress=advance,
    )
    robot_source = BagRobot(robot_samples(robot), url=rig.robot_url, frequency_hz=robot_rate)
    robot_start = robot_source.peek_receive_ns()  # the clock starts at the first sample of either
    config = RecorderConfig(
        out_dir=Path(options.out_dir),
        trial=trial,
        rig=RigConfig(unit=options.unit, rate_hz=max(1.0, min(rate, 1000.0)), sync=options.sync_mode),
        sync=SyncConfig(rate_hz=max(1.0, min(rate, 1000.0)), mode=options.sync_mode),
    )
    session = RecordingSession(
        config,
        takktile=takktile,
        robot=robot_source,
        clock=VirtualClock(min(t_first, robot_start if robot_start is not None else t_first)),
        writer=writer,
        rig_info=rig,
        software=software,
    )
    result: RecordingResult = session.replay()
    if advance is not None:
        advance(takktile.delivered % 500)
    log.info("imported %s → %s (%d samples)", trial.imported_from, result.path, result.timing.samples)
    return ImportedTrial(
        path=result.path,
        bags=recording.bags,
        samples=result.timing.samples,
        duration_s=(t_last - t_first) / 1e9,
        streams=streams,
        messages=dict(result.messages),
        notes=tuple(notes),
    )


def _notes(
    recording: _Recording, k: int, tactile: TactileColumns, robot: RobotColumns, options: ImportOptions
) -> list[str]:
    notes = [f"imported from {recording.kind} bag: {recording.streams.describe()}"]
    if len(recording.segments) > 1:
        notes.append(
            f"segment {k + 1} of {len(recording.segments)} (split at tactile gaps > {options.gap_s:g} s)"
        )
    notes.extend(tactile.notes)
    notes.append("no compensation coefficients in the bag: kPa fields are NaN")
    notes.append(f"velocity taken as the {options.velocity_frame}-frame twist")
    notes.extend(robot.notes)
    for stream, s in recording.series.items():
        if s.note:
            notes.append(s.note)
        if s.dropped:
            notes.append(f"{s.dropped} {stream} message(s) on {s.topic} skipped (array length differs)")
    if options.notes:
        notes.append(options.notes)
    return notes


def _software(recording: _Recording, k: int, options: ImportOptions, rate_hz: float) -> SoftwareInfo:
    return SoftwareInfo(
        slipkit_version=slipkit_version(),
        git_revision=options.git_revision,
        python=sys.version.split()[0],
        configuration={
            "import": {
                "bags": [str(p) for p in recording.bags],
                "bag_kind": recording.kind,
                "streams": recording.layouts,
                "velocity_frame": options.velocity_frame,
                "trial_per": options.trial_per,
                "segment": k,
                "segments": len(recording.segments),
                "gap_s": options.gap_s,
                "tare_adc": list(recording.tactile.tare_adc),
            },
            "sync": {"mode": options.sync_mode, "rate_hz": rate_hz},
        },
    )


def _iso(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")
