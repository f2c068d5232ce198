"""Re-synchronise a recorded trial: its raw streams replayed through a new `RecordingSession`.

`/takktile/raw` (with the trial's calibration), `/robot/state` and, when the FT300 was the force
source, `/ft/wrench` (with the rig's mounting and the contact record's tare) become replay sources, so a
trial can be synchronised again with another sync mode or loop configuration, or checked to come
out the same. (The bag importer builds its sources the same way, from a bag.) `recorder.replay`
plays trials through the same session to consumers, at real pace or as fast as possible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from recorder.clock import ReplayClock, VirtualClock
from recorder.errors import RecorderConfigError
from recorder.ft_mount import FtMount, FtTare
from recorder.ft_stream import FtStream
from recorder.interp import Vector6
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.sidecar import SideConsumer
from recorder.sources import Compensated, FrameLike, ListReplaySource, RobotSample, TakkTileInfo
from recorder.sync import SyncConfig
from recorder.takktile_frames import FrameDecoder, PressureFrame, RawFrame, TakkTileCalibrator
from recorder.wrench import WrenchSample
from schemas import topics
from schemas.metadata import Calibration, RigInfo, TrialInfo
from schemas.trial import TrialReader

#: The replayed wrist sensor's stream name (the live drivers' name, in counters and diagnostics).
FT300_NAME = "ft300"


class RecordedTakkTile(ListReplaySource[RawFrame]):
    """A recorded trial's frames as a TakkTile device, compensated with the trial's calibration."""

    def __init__(self, frames: list[RawFrame], calibration: Calibration, alive_map: tuple[int, ...]) -> None:
        super().__init__("takktile", frames)
        self._calibration = calibration
        self._calibrator = TakkTileCalibrator.from_metadata(calibration)
        self._alive_map = alive_map
        # Every frame compensated up front in one array pass (the per-frame call costs ~30 us,
        # a third of an unpaced replay); keyed by identity: the replay hands back these objects.
        self._compensated = {
            id(frame): _compensated(p)
            for frame, p in zip(frames, self._calibrator.calibrate_many(frames), strict=True)
        }

    def info(self) -> TakkTileInfo:
        return TakkTileInfo(url="replay", alive_map=self._alive_map, frame_rate_hz=100.0)

    def calibration(self) -> Calibration:
        return self._calibration

    def compensate(self, frame: FrameLike) -> Compensated:
        known = self._compensated.get(id(frame))
        if known is not None:
            return known
        if not isinstance(frame, RawFrame):
            raise TypeError(f"expected a RawFrame, got {type(frame).__name__}")
        return _compensated(self._calibrator.calibrate(frame))


def _compensated(p: PressureFrame) -> Compensated:
    return Compensated(
        pressure_kpa=p.pressure_kpa,
        pressure_zeroed_kpa=p.pressure_zeroed_kpa,
        temperature_c=p.temperature_c,
        pressure_zeroed_counts=p.pressure_zeroed_counts,
    )


def replayable_records(reader: TrialReader) -> tuple[Calibration, RigInfo]:
    """The open trial's calibration and rig; RecorderConfigError when it cannot be replayed."""
    path, calibration, rig = reader.path, reader.calibration, reader.rig
    if calibration is None or rig is None or not calibration.barometers:
        raise RecorderConfigError(f"{path}: no calibration or rig record; only recorded trials replay")
    if rig.force_source not in ("tcp", "none", "ft300") and not rig.force_source.startswith("bag:"):
        # Its /sync/sample wrench came from a stream this replay does not feed: it would silently
        # put the controller's force there instead.
        raise RecorderConfigError(
            f"{path}: recorded with the {rig.force_source} force source, which does not replay"
        )
    return calibration, rig


def recorded_wrench(reader: TrialReader, *, clock: ReplayClock | None = None) -> FtStream | None:
    """The trial's wrist-sensor readings (`/ft/wrench`) as a replayed `FtStream` with the rig's
    mounting and the contact record's tare, when its force source was the FT300 (else None).

    The readings before the trial began (the tare's) are not recorded: the robot samples ahead of
    the first recorded reading get no wrench (NaN) where the recording interpolated one.
    """
    rig = reader.rig
    if rig is None or rig.force_source != "ft300":
        return None
    ft = reader.frame(topics.FT_WRENCH)
    wrench = ft.select([f"wrench_{i}" for i in range(6)]).to_numpy().tolist()
    samples = [
        WrenchSample(receive_ns=r, seq=d, fx=w[0], fy=w[1], fz=w[2], mx=w[3], my=w[4], mz=w[5])
        for r, d, w in zip(ft["receive_ns"].to_list(), ft["device_seq"].to_list(), wrench, strict=True)
    ]
    mount = FtMount(
        rotation=_vec3(rig.force_mount_rotation),
        tip_m=_vec3(rig.force_tip_m),
        tool_mass_kg=rig.force_tool_mass_kg,
        tool_cog_m=_vec3(rig.force_tool_cog_m),
    )
    stream = FtStream(ListReplaySource(FT300_NAME, samples), mount, clock=clock, url="replay")
    contact = reader.contact
    if contact is not None and len(contact.tare_bias) == 6:
        # Only the bias enters the wrench (recorder.ft_mount.fingertip_wrench); the rest is what
        # the record kept of the tare.
        stream.tare_value = FtTare(
            bias=_vec6(contact.tare_bias),
            reading=(math.nan,) * 6,
            spread=_vec6(contact.tare_spread) if len(contact.tare_spread) == 6 else (math.nan,) * 6,
            readings=contact.rest_readings,
            stamp_ns=contact.zeroed_stamp_ns,
            tcp_pose=(math.nan,) * 6,
        )
    return stream


def _vec3(values: Sequence[float]) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2])) if len(values) == 3 else (0.0, 0.0, 0.0)


def _vec6(values: Sequence[float]) -> Vector6:
    a, b, c, d, e, f = (float(v) for v in values)
    return (a, b, c, d, e, f)


def recorded_sources(path: Path) -> tuple[RecordedTakkTile, ListReplaySource[RobotSample]]:
    """The trial's frames and robot samples as replay sources."""
    with TrialReader(path) as reader:
        return _sources(reader)


def _sources(reader: TrialReader) -> tuple[RecordedTakkTile, ListReplaySource[RobotSample]]:
    calibration, rig = replayable_records(reader)
    raw, robot = reader.frame(topics.TAKKTILE_RAW), reader.frame(topics.ROBOT_STATE)
    n = len(calibration.barometers)
    decoder = FrameDecoder(n)
    padc = raw.select([f"pressure_adc_{i}" for i in range(n)]).to_numpy()
    tadc = raw.select([f"temperature_adc_{i}" for i in range(n)]).to_numpy()
    receive = raw["receive_ns"].to_list()
    # Trials from before sample times were recorded: their frames were stamped at receipt.
    sample = raw["sample_ns"].to_list() if "sample_ns" in raw.columns else receive
    frames = [
        decoder.from_counts(int(r), padc[k], tadc[k], sample_ns=int(s))
        for k, (r, s) in enumerate(zip(receive, sample, strict=True))
    ]
    pose, speed, force = (
        _vectors(robot.select([f"{name}_{i}" for i in range(6)]).to_numpy())
        for name in ("tcp_pose", "tcp_speed", "tcp_force")
    )
    samples = [
        RobotSample(
            controller_time_s=c,
            receive_ns=r,
            sample_ns=s,
            tcp_pose=pose[k],
            tcp_speed=speed[k],
            tcp_force=force[k],
        )
        for k, (c, r, s) in enumerate(
            zip(
                robot["controller_time_s"].to_list(),
                robot["receive_ns"].to_list(),
                robot["sample_ns"].to_list(),
                strict=True,
            )
        )
    ]
    return RecordedTakkTile(frames, calibration, rig.alive_map), ListReplaySource("robot", samples)


def trial_session(
    path: Path,
    out_dir: Path | None,
    *,
    trial_id: str,
    sync: SyncConfig | None = None,
    clock: ReplayClock | None = None,
    taps: Sequence[object] = (),
    detector: SideConsumer | None = None,
) -> RecordingSession:
    """A session (not yet replayed) over `path`'s raw streams, writing OUT_DIR/<trial_id>.mcap, or
    no file when `out_dir` is None; `clock`: a `VirtualClock` (default) or a `PacedClock`;
    `taps`: further listeners of the loop (`RecordingSession`); `detector`: a live detector
    (`RecorderConfig.detector`: its answers on /detector/output when a file is written).

    The stamps stay those of the recording, so its `contact` record (the force zeroing) carries over."""
    clock = clock or VirtualClock()
    with TrialReader(path) as reader:
        takktile, robot = _sources(reader)
        wrench = recorded_wrench(reader, clock=clock)
        contact = reader.contact
    info = TrialInfo(trial_id=trial_id, source="imported")
    config = RecorderConfig(
        out_dir=path.parent if out_dir is None else out_dir,
        trial=info,
        sync=sync,
        contact=contact,
        write_trial=out_dir is not None,
        detector=detector,
    )
    return RecordingSession(config, takktile=takktile, robot=robot, clock=clock, wrench=wrench, taps=taps)


def replay_trial(
    path: Path, out_dir: Path, *, trial_id: str, sync: SyncConfig | None = None
) -> RecordingResult:
    """Replay `path`'s raw streams into OUT_DIR/<trial_id>.mcap (sync: the loop's configuration),
    as fast as possible."""
    return trial_session(path, out_dir, trial_id=trial_id, sync=sync).replay()


def _vectors(rows: npt.NDArray[np.float64]) -> list[Vector6]:
    return [(a, b, c, d, e, f) for a, b, c, d, e, f in rows.tolist()]
