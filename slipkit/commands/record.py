"""`slipkit record`: one trial from the TakkTile fingertip and the arm, synchronised at 100 Hz."""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.live import Live

from schemas.metadata import ContactInfo, TrialInfo
from schemas.vocabulary import SURFACES, standard_radius_m
from slipkit.detection import DETECTOR_HELP, MODEL_HELP, detector_summary, live_detector
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted
from slipkit.outdir import output_directory

if TYPE_CHECKING:  # imported where used: `slipkit --help` and the other commands skip them
    from detectors.live import LiveDetector
    from recorder.rigfile import RigConfig
    from recorder.session import RecordingResult, RecordingSession
    from slipkit.replayview import SessionView

_log = logging.getLogger(__name__)
#: How a recording without a maneuver decides contact (its `contact` record; issue 14).
CONTACT = ContactInfo(
    rule="barometers",
    force_zeroed=False,
    note="no force zeroing (slipkit record drives no maneuver): contact is decided by the barometers only",
)
PANEL_PERIOD_S = 0.25


def surface_fields(surface: str) -> dict[str, Any]:
    """TrialInfo's surface fields for a rig surface name."""
    radius = standard_radius_m(surface)
    if surface.startswith("cylinder-"):
        return {"surface": "cylinder", "surface_axis": surface[-1], "surface_radius_m": radius}
    return {"surface": surface} if radius is None else {"surface": surface, "surface_radius_m": radius}


def free_trial_name(out_dir: Path, now: datetime | None = None) -> str:
    """`trial-YYYYmmdd-HHMMSS`, with a suffix if that name is taken (never overwrite)."""
    from schemas.writer import partial_path

    base = f"trial-{(now or datetime.now()):%Y%m%d-%H%M%S}"
    name, n = base, 1
    while (out_dir / f"{name}.mcap").exists() or partial_path(out_dir / f"{name}.mcap").exists():
        n += 1
        name = f"{base}-{n}"
    return name


def _pause_s(started: float, duration_s: float | None) -> float:
    """How long to wait before the next look: 4 Hz for the panel (rendering costs ~5 ms of the
    GIL each time), less to stop on time."""
    if duration_s is None:
        return PANEL_PERIOD_S
    return max(0.001, min(PANEL_PERIOD_S, started + duration_s - time.monotonic()))


class _Signals:
    """Ctrl-C, SIGTERM and SIGHUP during `record`.

    While the rig and the devices start, a signal stops the start (raises `Interrupted`; nothing
    is recorded). Once recording, the first finishes the trial (a complete file, exit 0: it is
    how a recording without --duration ends) and the second makes `_supervise` abandon it as a
    recoverable `.partial`; after the trial, they change nothing (the third still kills).
    """

    def __init__(self) -> None:
        self.session: RecordingSession | None = None

    def _recording(self) -> RecordingSession | None:
        session = self.session
        return session if session is not None and (session.running or session.wait(0)) else None

    def first(self, exc: Interrupted) -> None:
        session = self._recording()
        if session is None:
            raise exc
        session.request_stop()

    def second(self) -> None:
        if self._recording() is None:
            raise Interrupted(INTERRUPTS.signum or signal.SIGINT)


def _supervise(session: RecordingSession, *, duration_s: float | None, trial: str) -> RecordingResult | None:
    """Show the live panel until the trial ends; None if it was aborted (second Ctrl-C)."""
    from slipkit.recordview import render_status

    console = Console(stderr=True)
    started = time.monotonic()
    hint = "Ctrl-C finishes · twice aborts"
    live = Live(console=console, transient=True, auto_refresh=False) if console.is_terminal else None
    with live or contextlib.nullcontext():
        while not session.wait(_pause_s(started, duration_s)):
            if duration_s is not None and time.monotonic() - started >= duration_s:
                session.request_stop()
            if session.failed is not None:
                session.request_stop()
            if INTERRUPTS.count >= 2:
                result = session.abort()
                if not result.complete:
                    return None
                break
            if live is not None:
                shown = "finishing… (Ctrl-C again aborts)" if INTERRUPTS.count else hint
                live.update(render_status(session.status(), trial=trial, hint=shown), refresh=True)
    return session.stop()


def register(app: typer.Typer) -> None:
    @app.command("record")
    def record_command(  # noqa: PLR0917  # one parameter per command-line option
        out_dir: Annotated[
            Path, typer.Argument(help="Directory for the trial file (default: the current one).")
        ] = Path("."),
        sim: Annotated[
            bool,
            typer.Option(
                "--sim", help="Start the simulated rig on a free loopback address and record from it."
            ),
        ] = False,
        rig_file: Annotated[
            Path | None, typer.Option("--rig", help="Rig file (rig.toml): devices, mounting, rate, limits.")
        ] = None,
        takktile: Annotated[
            str | None,
            typer.Option(
                "--takktile",
                help="TakkTile URL: takktile://usb[?serial=S] (default) or takktile://sim?feed=HOST:PORT.",
            ),
        ] = None,
        unit: Annotated[
            int | None,
            typer.Option(
                "--unit", help="Board row 0..7 recorded in /sync/sample (default: the first fully alive row)."
            ),
        ] = None,
        rate_hz: Annotated[
            float | None,
            typer.Option("--rate-hz", help="TakkTile frame rate and sync rate in Hz (default 100)."),
        ] = None,
        robot: Annotated[str | None, typer.Option("--robot", help="Robot URL: ur://HOST (RTDE).")] = None,
        duration: Annotated[
            float | None,
            typer.Option("--duration", help="Stop after this many seconds (default: until Ctrl-C)."),
        ] = None,
        trial: Annotated[
            str | None,
            typer.Option("--trial", help="Trial name, the file's stem (default: trial-<timestamp>)."),
        ] = None,
        surface: Annotated[
            str, typer.Option("--surface", help=f"Surface under the fingertip: {', '.join(SURFACES)}.")
        ] = "planar",
        material: Annotated[
            str | None, typer.Option("--material", help="Surface material (default: plastic).")
        ] = None,
        operator: Annotated[str, typer.Option("--operator", help="Who recorded the trial.")] = "",
        notes: Annotated[str, typer.Option("--notes", help="Free-text notes stored with the trial.")] = "",
        sync: Annotated[
            str | None,
            typer.Option(
                "--sync", help="Robot state per frame: interpolate (default) or last (last sample received)."
            ),
        ] = None,
        detector: Annotated[
            str | None, typer.Option("--detector", metavar="SPEC", help=DETECTOR_HELP)
        ] = None,
        model: Annotated[Path | None, typer.Option("--model", metavar="FILE", help=MODEL_HELP)] = None,
        view: Annotated[
            bool,
            typer.Option(
                "--view",
                help="Show the recording live in a Rerun viewer (spawned if none runs); it never slows "
                "the loop (a view that lags loses samples, the trial none).",
            ),
        ] = False,
    ) -> None:
        """Record one trial: every TakkTile frame, every RTDE sample and a 100 Hz /sync/sample stream.

        Writes OUT_DIR/NAME.mcap (never overwrites; NAME.mcap.partial while recording). Ctrl-C
        (or SIGTERM, SIGHUP) finishes the trial cleanly; a second one aborts and leaves the
        .partial for `slipkit recover`. Prints the timing report at the end. No maneuver runs, so
        the force is not zeroed: the trial's contact is decided by the barometers only (its
        `contact` record says so; `slipkit run` zeroes the force before each trial).
        """
        from recorder.rigfile import RigConfig, load_rig
        from recorder.timing import format_report
        from schemas.writer import partial_path

        if surface not in SURFACES:
            raise CliError(f"--surface must be one of {', '.join(SURFACES)}, got {surface!r}")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise CliError(f"--duration must be a finite number of seconds > 0, got {duration}")
        if sim and (takktile or robot):
            raise CliError("--sim starts its own rig and devices; drop --takktile and --robot")
        output_directory(out_dir, "OUT_DIR")
        rig = load_rig(rig_file) if rig_file is not None else RigConfig()
        rig = rig.with_overrides(
            takktile_url=takktile, robot_url=robot, unit=unit, rate_hz=rate_hz, sync=sync
        )
        name = trial or free_trial_name(out_dir)
        fields: dict[str, Any] = surface_fields(surface)
        if material:
            fields["material"] = material
        info = TrialInfo(
            trial_id=name,
            operator=operator,
            notes=notes,
            started_at=datetime.now(UTC).isoformat(timespec="seconds"),
            source="simulated" if sim else "recorded",
            **fields,
        )
        signals = _Signals()
        try:
            with (
                INTERRUPTS.taken_over(first=signals.first, second=signals.second),
                contextlib.ExitStack() as stack,
            ):
                if not sim and not rig.robot_url:
                    raise CliError(
                        "no robot: pass --robot ur://HOST, set [robot] url in the --rig file, or use --sim"
                    )
                live = stack.enter_context(live_detector(detector, model))  # checked before the rig
                if sim:
                    rig = rig.with_overrides(**_start_sim(stack, surface, duration))
                result = _record(rig, out_dir, info, duration, sim=sim, signals=signals, live=live, view=view)
        except Interrupted as exc:  # while the rig or the devices were starting
            raise exc.with_message(f"{exc.message} while starting; nothing was recorded") from exc
        if result is None:
            partial = partial_path(out_dir / f"{name}.mcap")
            typer.echo(
                f"aborted: the data so far is in {partial}; recover it with `slipkit recover {partial}`"
            )
            raise typer.Exit(INTERRUPTS.exit_code)
        typer.echo(f"recorded {result.path}")
        typer.echo(f"  contact: {CONTACT.note}")
        for line in format_report(result.timing, rig.rate_hz):
            typer.echo(f"  {line}")
        for line in detector_summary(live):
            typer.echo(f"  {line}")


def _start_sim(stack: contextlib.ExitStack, surface: str, duration: float | None) -> dict[str, Any]:
    from sim.launcher import SimRig, SimRigConfig  # only --sim touches the simulation

    lifetime = 3600.0 if duration is None else duration + 120.0
    sim_rig = SimRig(SimRigConfig(controller="cb3", surface=surface, lifetime_s=lifetime))
    stack.callback(sim_rig.stop)  # before starting: a Ctrl-C while it starts must stop it too
    sim_rig.start()
    from slipkit.devices import sim_ft300_mount, sim_ft300_url

    # The simulated rig carries the thesis's FT300 (through its URCap): recorded on /ft/wrench.
    return {
        "robot_url": sim_rig.robot_url,
        "takktile_url": sim_rig.takktile_url,
        "force_source": "ft300",
        "force_url": sim_ft300_url(sim_rig.ft300_urcap_address),
        "force_mount": sim_ft300_mount(),
    }


def _record(
    rig: RigConfig,
    out_dir: Path,
    info: TrialInfo,
    duration: float | None,
    *,
    sim: bool,
    signals: _Signals,
    live: LiveDetector | None,
    view: bool = False,
) -> RecordingResult | None:
    from recorder.session import RecorderConfig, RecordingSession
    from slipkit.devices import open_ft300, open_robot, open_takktile
    from slipkit.version import git_revision

    config = RecorderConfig(
        out_dir=out_dir,
        trial=info,
        rig=rig,
        git_revision=git_revision(),
        configuration={"command": "record", "sim": sim, "duration_s": duration},
        contact=CONTACT,
        detector=live,
    )
    session = RecordingSession(
        config,
        takktile=lambda: open_takktile(
            rig.takktile_url, rate_hz=rig.rate_hz, sample_delay_us=rig.sample_delay_us
        ),
        robot=lambda: open_robot(rig.robot_url, frequency_hz=rig.rtde_frequency_hz),
        wrench=(lambda: open_ft300(rig.force_url, rig.force_mount)) if rig.force_source == "ft300" else None,
    )
    shown = _live_view(session, rig, info, detector=live is not None) if view else None
    signals.session = session  # acts on the signals once it records
    try:
        session.start()
        _log.info("%s: %s", info.trial_id, CONTACT.note)
        return _supervise(session, duration_s=duration, trial=info.trial_id)
    finally:
        if shown is not None:
            shown.close()


def _live_view(session: RecordingSession, rig: RigConfig, info: TrialInfo, *, detector: bool) -> SessionView:
    """`--view`: a live Rerun view of the session (and its detector's lane), spawned if none runs."""
    from slipkit.replayview import ReplayView, SessionView
    from viewer.live import LiveViewConfig

    config = LiveViewConfig(trial=info, sensor_to_tcp=rig.sensor_to_tcp, sink="spawn", detector=detector)
    return SessionView(session, ReplayView(config))
