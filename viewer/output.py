"""Where logged trials go: an .rrd file per trial, a native viewer, or a web viewer served locally.

Every trial becomes its own recording (a fresh recording id, the trial id as recording name) of
application id "slipkit" (or "slipkit_trial" for `raw` loads), so several trials open side by side
in one viewer and share its blueprint.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import tempfile
import uuid
import webbrowser
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from viewer.blueprint import APPLICATION_ID, RAW_APPLICATION_ID, raw_trial_blueprint, trial_blueprint
from viewer.errors import ViewerConnectionError, ViewerError
from viewer.process import LOOPBACK, port_open, serve_files, stop_process
from viewer.trial_log import LogOptions, LogSummary, TrialData, log_trial, read_trial

RRD_SUFFIX = ".rrd"
#: Longest wait for a recording to reach its sink (a file, or a viewer's gRPC server).
FLUSH_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class ViewedTrial:
    """One trial as logged: where from, which recording, what was sent (None for raw loads)."""

    trial_path: Path
    trial_id: str
    recording_id: str
    summary: LogSummary | None
    output: Path | None = None


def default_output(trial_path: Path) -> Path:
    """TRIAL.mcap → TRIAL.rrd next to it (TRIAL.mcap.partial → TRIAL.partial.rrd)."""
    name = trial_path.name
    if name.endswith(".mcap.partial"):
        stem = name.removesuffix(".mcap.partial") + ".partial"
    else:
        stem = name.removesuffix(".mcap") if name.endswith(".mcap") else trial_path.stem
    return trial_path.with_name(stem + RRD_SUFFIX)


def outputs_for(trials: Sequence[Path], save: Path | None) -> list[Path]:
    """The .rrd of each trial: next to it, `save` itself (one trial) or `save`/TRIAL.rrd (several)."""
    if save is None:
        return [default_output(t) for t in trials]
    if len(trials) == 1 and save.suffix == RRD_SUFFIX:
        return [save]
    if save.suffix == RRD_SUFFIX:
        raise ViewerError(
            f"{len(trials)} trials make {len(trials)} recordings, one .rrd each: give a directory to "
            f"--save, not the file {save}."
        )
    return [save / default_output(t).name for t in trials]


def blueprint_for(
    options: LogOptions, data: TrialData | None = None, *, detector: bool | None = None
) -> rrb.Blueprint:
    """The layout the recordings of `options` open with (the 3D camera aimed at `data`'s path; the
    detector lane when `detector`, by default when `data` has a detector's answers)."""
    if options.raw:
        return raw_trial_blueprint()
    if detector is None:
        detector = data is not None and data.has_detector
    return trial_blueprint(raw_counts=options.raw_counts, look_at_m=path_centre(data), detector=detector)


def path_centre(data: TrialData | None) -> tuple[float, float, float] | None:
    """The median TCP position of a trial (base frame), if it has one."""
    names = [f"tcp_pose_{i}" for i in range(3)]
    if data is None or data.sync.height == 0 or not set(names) <= set(data.sync.columns):
        return None
    xyz = data.sync.select(names).to_numpy().astype(np.float64)
    xyz = xyz[np.isfinite(xyz).all(axis=1)]
    if xyz.size == 0:
        return None
    x, y, z = np.median(xyz, axis=0)
    return float(x), float(y), float(z)


def new_recording(data: TrialData, options: LogOptions) -> rr.RecordingStream:
    """A recording of its own for one trial, named after the trial."""
    application_id = RAW_APPLICATION_ID if options.raw else APPLICATION_ID
    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
    rec.send_recording_name(data.trial.trial_id)
    if data.sync.height:
        rec.send_recording_start_time_nanos(int(data.sync.get_column("log_time_ns")[0]))
    return rec


def _load(trial_path: Path, options: LogOptions) -> TrialData:
    return read_trial(trial_path, frames=not options.raw)


def _log(rec: rr.RecordingStream, data: TrialData, options: LogOptions) -> LogSummary | None:
    if options.raw:
        assert data.path is not None
        rec.log_file_from_path(data.path)
        return None
    return log_trial(rec, data, options)


def _flush(rec: rr.RecordingStream) -> None:
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    except RuntimeError as exc:  # rerun raises RuntimeError when a sink cannot take the data
        raise ViewerConnectionError(f"sending the recording failed: {exc}.") from exc


def save_trial(trial_path: Path | str, output: Path | str, options: LogOptions | None = None) -> ViewedTrial:
    """Log one trial into the .rrd `output` (written to a temporary name, then renamed)."""
    trial_path, output = Path(trial_path), Path(output)
    if output.suffix != RRD_SUFFIX:
        raise ViewerError(f"recordings are saved as .rrd files, got {output}.")
    if not output.parent.is_dir():
        raise ViewerError(f"output directory {output.parent} does not exist.")
    options = options or LogOptions()
    data = _load(trial_path, options)
    rec = new_recording(data, options)
    partial = output.with_name(output.name + ".partial")
    # Encoded in memory and written by us: rerun's own file sink (rec.save) hangs when its first
    # write fails (a full disk, a file-size limit), where this is one clear error.
    stream = rr.binary_stream(recording=rec)
    try:
        rec.send_blueprint(blueprint_for(options, data), make_active=False, make_default=True)
        summary = _log(rec, data, options)
        try:
            encoded = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S) or b""
        except RuntimeError as exc:  # rerun raises RuntimeError when the flush fails
            raise ViewerConnectionError(f"encoding the recording failed: {exc}.") from exc
        rec.disconnect()
        try:
            partial.write_bytes(encoded)
            os.replace(partial, output)
        except OSError as exc:
            raise ViewerError(f"{output}: cannot write the recording: {exc.strerror or exc}.") from exc
    except BaseException:
        rec.disconnect()
        partial.unlink(missing_ok=True)
        raise
    return ViewedTrial(trial_path, data.trial.trial_id, rec.get_recording_id(), summary, output)


def stream_trials(
    trials: Sequence[Path],
    connect: Callable[[rr.RecordingStream, int, Sequence[TrialData]], None],
    options: LogOptions,
) -> tuple[list[ViewedTrial], list[rr.RecordingStream]]:
    """Log each trial into its own recording, attached to its sink by `connect(rec, index, datas)`
    (`datas[index]` is the trial's; all of them, for a layout they share).

    The recordings are returned too: a served recording keeps its server alive only while it lives.
    """
    datas = [_load(Path(t), options) for t in trials]  # refuse a bad input before touching a viewer
    viewed: list[ViewedTrial] = []
    recordings: list[rr.RecordingStream] = []
    for index, (path, data) in enumerate(zip(trials, datas, strict=True)):
        rec = new_recording(data, options)
        connect(rec, index, datas)
        summary = _log(rec, data, options)
        recordings.append(rec)
        viewed.append(ViewedTrial(Path(path), data.trial.trial_id, rec.get_recording_id(), summary))
    for rec in recordings:
        _flush(rec)
    return viewed, recordings


def send_to_viewer(trials: Sequence[Path], url: str, options: LogOptions | None = None) -> list[ViewedTrial]:
    """Log trials straight into the viewer at `url` (e.g. the one `spawn_viewer` started)."""
    options = options or LogOptions()

    def connect(rec: rr.RecordingStream, index: int, datas: Sequence[TrialData]) -> None:
        # all trials share one blueprint (one application id): aim it at the first trial's path,
        # with the detector lane if any of them has a detector's answers
        if index == 0:
            detector = any(d.has_detector for d in datas)
            rec.connect_grpc(url, default_blueprint=blueprint_for(options, datas[0], detector=detector))
        else:
            rec.connect_grpc(url, default_blueprint=None)

    viewed, recordings = stream_trials(trials, connect, options)
    for rec in recordings:
        rec.disconnect()
    return viewed


@dataclass(frozen=True, kw_only=True)
class WebServer:
    """Ports of a served web viewer (both bound to loopback)."""

    web_port: int = 9090
    grpc_port: int = 9876
    open_browser: bool = False

    def __post_init__(self) -> None:
        for name in ("web_port", "grpc_port"):
            port = getattr(self, name)
            if not 1 <= port <= 65535:
                raise ViewerError(f"{name.replace('_', ' ')} must be 1..65535, got {port}.")
        if self.web_port == self.grpc_port:
            raise ViewerError(f"the web and gRPC ports must differ, both are {self.web_port}.")

    @property
    def url(self) -> str:
        """The page to open: the web viewer, pointed at the gRPC server."""
        return f"http://{LOOPBACK}:{self.web_port}/?url=rerun%2Bhttp%3A%2F%2F{LOOPBACK}%3A{self.grpc_port}%2Fproxy"


def serve_web(
    trials: Sequence[Path],
    server: WebServer,
    options: LogOptions | None = None,
    *,
    serve_s: float,
    started: Callable[[str], None] | None = None,
) -> list[ViewedTrial]:
    """Serve the trials to a web viewer on loopback for `serve_s` seconds (Ctrl-C stops early).

    The trials are logged into .rrd files in a temporary directory, which the viewer binary serves
    (web page and gRPC, both bound to 127.0.0.1); the files are removed when serving ends.
    """
    options = options or LogOptions()
    if not (math.isfinite(serve_s) and serve_s > 0):
        raise ViewerError(f"the serving time must be a finite number of seconds > 0, got {serve_s!r}.")
    for port in (server.web_port, server.grpc_port):
        if port_open(LOOPBACK, port):
            raise ViewerConnectionError(f"port {port} on {LOOPBACK} is in use; choose another port.")
    with tempfile.TemporaryDirectory(prefix="slipkit-view-") as folder:
        outputs = [Path(folder) / f"{i:03d}-{default_output(Path(t)).name}" for i, t in enumerate(trials)]
        viewed = [save_trial(t, o, options) for t, o in zip(trials, outputs, strict=True)]
        process = serve_files(outputs, web_port=server.web_port, grpc_port=server.grpc_port)
        try:
            if server.open_browser:
                webbrowser.open(server.url)
            if started is not None:
                started(server.url)
            try:
                code = process.wait(serve_s)
            except subprocess.TimeoutExpired:
                code = None
            if code is not None:
                raise ViewerConnectionError(f"the Rerun web viewer server stopped early (exit code {code}).")
        finally:
            stop_process(process)
    return [dataclasses.replace(v, output=None) for v in viewed]
