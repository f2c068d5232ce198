"""Rerun logging of trials, offline and live.

`log_trial` sends a whole trial to a `rerun.RecordingStream` in bulk (`send_columns`); `save_trial`,
`send_to_viewer` and `serve_web` put it in an .rrd, a native viewer or a local web viewer;
`trial_blueprint` is the layout they open with. `LiveView` streams a recording as it happens from
a background thread that can never slow or stop the recording loop. See docs/viewer.md.
"""

from viewer.blueprint import (
    APPLICATION_ID,
    RAW_APPLICATION_ID,
    SHIPPED_BLUEPRINT,
    raw_trial_blueprint,
    save_raw_blueprint,
    trial_blueprint,
)
from viewer.errors import TrialInputError, ViewerConnectionError, ViewerError
from viewer.live import SINKS, LiveView, LiveViewConfig, ManeuverStateLike, SyncResultLike, SyncSampleLike
from viewer.output import (
    ViewedTrial,
    WebServer,
    default_output,
    outputs_for,
    save_trial,
    send_to_viewer,
    serve_web,
)
from viewer.process import grpc_url, spawn_viewer, viewer_executable
from viewer.surfaces import SurfaceGeometry, surface_archetype, surface_geometry
from viewer.trial_log import LogOptions, LogSummary, TrialData, log_trial, read_trial

__all__ = [
    "APPLICATION_ID",
    "RAW_APPLICATION_ID",
    "SHIPPED_BLUEPRINT",
    "SINKS",
    "LiveView",
    "LiveViewConfig",
    "LogOptions",
    "LogSummary",
    "ManeuverStateLike",
    "SurfaceGeometry",
    "SyncResultLike",
    "SyncSampleLike",
    "TrialData",
    "TrialInputError",
    "ViewedTrial",
    "ViewerConnectionError",
    "ViewerError",
    "WebServer",
    "default_output",
    "grpc_url",
    "log_trial",
    "outputs_for",
    "raw_trial_blueprint",
    "read_trial",
    "save_raw_blueprint",
    "save_trial",
    "send_to_viewer",
    "serve_web",
    "spawn_viewer",
    "surface_archetype",
    "surface_geometry",
    "trial_blueprint",
    "viewer_executable",
]
