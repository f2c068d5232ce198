"""`slipkit view`: log trials to Rerun — an .rrd per trial (default), a native viewer, or a web viewer."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from slipkit.errors import CliError
from slipkit.outdir import output_directory

if TYPE_CHECKING:
    from viewer.output import ViewedTrial


def render(viewed: list[ViewedTrial], console: Console) -> None:
    """One row per trial: its recording, samples, slip share and output."""
    table = Table(show_edge=False, header_style="bold")
    for column in ("trial", "recording id", "samples", "slip samples", "output"):
        table.add_column(column, justify="right" if "samples" in column else "left")
    for v in viewed:
        samples = slip = "–"
        if v.summary is not None:
            samples = str(v.summary.samples)
            slip = str(v.summary.slip_samples)
        table.add_row(v.trial_id, v.recording_id, samples, slip, str(v.output or "viewer"))
    console.print(table)


def _check_modes(save: Path | None, spawn: bool, serve: bool, port: int | None) -> None:
    chosen = [
        name for name, on in (("--save", save is not None), ("--spawn", spawn), ("--serve-web", serve)) if on
    ]
    if len(chosen) > 1:
        raise CliError(f"choose one of --save, --spawn and --serve-web, not {' and '.join(chosen)}")
    if port is not None and not serve:
        raise CliError(
            "--port is the web viewer's HTTP port: it needs --serve-web (use --grpc-port for --spawn)"
        )
    if port is not None and not 1 <= port <= 65535:  # 0 used to serve on the default silently
        raise CliError(f"--port must be a TCP port 1..65535, got {port}")


def register(app: typer.Typer) -> None:
    @app.command("view")
    def view(
        names: Annotated[
            list[str],
            typer.Argument(
                metavar="TRIAL",
                help="Trial files (.mcap, or an unfinished .mcap.partial), as paths or fsspec URLs.",
            ),
        ],
        *,
        save: Annotated[
            Path | None,
            typer.Option(
                "--save",
                help="Write the .rrd here: a file for one trial, a directory (created) for several "
                "(TRIAL.rrd each). Default: TRIAL.rrd next to each trial.",
            ),
        ] = None,
        spawn: Annotated[
            bool, typer.Option("--spawn", help="Open a native Rerun viewer (or use the one on --grpc-port).")
        ] = False,
        serve_web_viewer: Annotated[
            bool,
            typer.Option("--serve-web", help="Serve a web viewer on 127.0.0.1 (open the printed URL)."),
        ] = False,
        port: Annotated[
            int | None, typer.Option(help="HTTP port of the web viewer with --serve-web. [default: 9090]")
        ] = None,
        grpc_port: Annotated[
            int,
            typer.Option(help="gRPC port of the spawned viewer (--spawn) or of the server (--serve-web)."),
        ] = 9876,
        serve_seconds: Annotated[
            float,
            typer.Option(help="With --serve-web: stop serving after this many seconds (Ctrl-C stops early)."),
        ] = 3600.0,
        open_browser: Annotated[
            bool, typer.Option(help="With --serve-web: open the page in a browser.")
        ] = False,
        raw_counts: Annotated[
            bool, typer.Option("--raw-counts", help="Also plot the six zeroed ADC counts (Padc minus tare).")
        ] = False,
        raw: Annotated[
            bool,
            typer.Option(
                "--raw",
                help="Load the MCAP topics as Rerun's own importer sees them, with a layout that plots "
                "their fields (no labels or fingertip-frame series).",
            ),
        ] = False,
    ) -> None:
        """Log trials to Rerun in bulk: pressures, 2x3 taxel image, fingertip speed and ω, normal force,
        slip label and maneuver phase lanes, the TCP path over the surface, the metadata.

        Each trial is its own recording (application id "slipkit"; "slipkit_trial" with --raw), on two
        timelines: host_time (MCAP log time) and sample (/sync/sample index).
        """
        _check_modes(save, spawn, serve_web_viewer, port)
        # Rerun (~0.5 s to import): only `view` loads it.
        from slipkit.trialfiles import local_files
        from viewer.errors import ViewerConnectionError
        from viewer.output import WebServer, outputs_for, save_trial, send_to_viewer, serve_web
        from viewer.process import LOOPBACK, port_open, spawn_viewer
        from viewer.trial_log import LogOptions, check_trials

        trials = local_files(names)
        check_trials(trials)  # a bad path fails before anything is written or spawned
        options = LogOptions(raw_counts=raw_counts, raw=raw)
        status = Console(stderr=True, highlight=False)
        out = Console(highlight=False)
        if spawn:
            url = spawn_viewer(port=grpc_port)
            viewed = send_to_viewer(trials, url, options)
            if not port_open(LOOPBACK, grpc_port):  # it listened, then died (no display): data lost
                raise ViewerConnectionError(
                    f"the Rerun viewer at {url} closed before it received the trials; is there a "
                    "display? Use --save to write an .rrd, or --serve-web to view in a browser."
                )
            render(viewed, out)
            status.print(f"sent {len(viewed)} trial(s) to the viewer at {url}", markup=False)
            return
        if serve_web_viewer:
            server = WebServer(
                web_port=9090 if port is None else port, grpc_port=grpc_port, open_browser=open_browser
            )

            def started(page: str) -> None:
                status.print(
                    f"serving the web viewer at {page} for {serve_seconds:g} s (Ctrl-C stops)", markup=False
                )

            viewed = serve_web(trials, server, options, serve_s=serve_seconds, started=started)
            render(viewed, out)
            return
        if save is not None and save.suffix != ".rrd":  # a directory: one TRIAL.rrd per trial in it
            output_directory(save, "--save")
        outputs = outputs_for(trials, save)
        viewed = []
        for trial, output in zip(trials, outputs, strict=True):
            viewed.append(save_trial(trial, output, options))
        render(viewed, out)
        files = " ".join(shlex.quote(str(v.output)) for v in viewed)
        status.print(f"open with: rerun {files}", markup=False)
