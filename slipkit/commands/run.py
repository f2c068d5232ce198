"""`slipkit run PLAN.toml`: run a campaign of maneuvers, each recorded as its own trial."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from schemas.vocabulary import standard_radius_m
from slipkit.detection import DETECTOR_HELP, MODEL_HELP, live_detector
from slipkit.detection import load as load_detector_options
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted
from slipkit.outdir import output_directory

if TYPE_CHECKING:  # imported where used: `slipkit --help` and the other commands skip them
    from maneuvers.campaign import CampaignRunner, ConnectedArm, RigEndpoints, RigProvider, TrialReport
    from maneuvers.plan import Plan, SurfaceSpec, TrialSpec
    from recorder.ft_mount import FtMount

#: Where the simulated rig's surfaces are: top at z = 0.200 m under the home pose; start 5 mm up.
SIM_START_POSE = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)

_err = Console(stderr=True, highlight=False)
_log = logging.getLogger(__name__)


def _connected_arm(host: str, rate_hz: float) -> ConnectedArm:
    from maneuvers.arm_link import ArmLink, ArmLinkConfig

    # ur-rtde runs in a child process: its crash on a lost link cannot take the stopping down.
    arm = ArmLink(ArmLinkConfig(host=host, frequency_hz=rate_hz))
    try:
        arm.connect()
    except BaseException:  # Ctrl-C while it connects: end the arm process now, not at our exit
        arm.close()
        raise
    return arm


def _endpoints(
    plan: Plan, robot_url: str, takktile_url: str, force_url: str, mount: FtMount | None = None
) -> RigEndpoints:
    from maneuvers.campaign import RigEndpoints
    from slipkit.devices import open_ft300, open_robot, open_takktile, parse_robot_url

    host = parse_robot_url(robot_url)
    rate = plan.rig.executor.control_rate_hz
    wrench_mount = mount or plan.rig.force_mount
    open_wrench = None
    if plan.rig.force_sensor == "ft300":
        if not force_url:
            raise CliError(
                "the plan regulates on the FT300 wrist sensor ([rig.force_sensor] source, the default) "
                'but gives no url: set [rig.force_sensor] url = "ft300+serial:///dev/ttyUSB0" (its USB '
                'adapter) or "ft300+urcap://ROBOT_IP" (the Robotiq URCap), or use --sim',
                exit_code=2,
            )
        open_wrench = lambda: open_ft300(force_url, wrench_mount)  # noqa: E731
    return RigEndpoints(
        robot_url=robot_url,
        takktile_url=takktile_url,
        open_arm=lambda: _connected_arm(host, rate),
        open_takktile=lambda: open_takktile(takktile_url, rate_hz=plan.rig.frame_rate_hz),
        open_robot=lambda: open_robot(robot_url),
        force_url=force_url,
        open_wrench=open_wrench,
    )


def _sim_rigs(plan: Plan, *, announce: bool = True) -> RigProvider:
    """One simulated rig per surface (its surface is fixed for the process's life); `announce`
    says so on stderr (the console's screen owns the terminal: it logs instead)."""
    from sim.launcher import SimRig, SimRigConfig  # only --sim touches the simulation
    from slipkit.devices import sim_ft300_mount, sim_ft300_url

    @contextlib.contextmanager
    def provide(surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        message = f"starting the simulated rig with the {surface.name} surface"
        if announce:
            _err.print(message)
        _log.info("%s", message)
        config = SimRigConfig(controller=plan.rig.sim_controller, surface=surface.name, lifetime_s=3600.0)
        rig = SimRig(config)
        try:  # not `with`: a Ctrl-C while it starts must stop it too
            rig.start()
            yield _endpoints(
                plan,
                rig.robot_url,
                rig.takktile_url,
                sim_ft300_url(rig.ft300_urcap_address),
                sim_ft300_mount(),
            )
        finally:
            rig.stop()

    return provide


def _real_rigs(plan: Plan, *, ask: bool) -> RigProvider:
    """The plan's devices; the operator mounts each surface in turn."""

    @contextlib.contextmanager
    def provide(surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        if ask and not typer.confirm(f"Mount the {surface.name} surface under the fingertip. Ready?"):
            raise typer.Abort()
        yield _endpoints(plan, plan.rig.robot_url, plan.rig.takktile_url, plan.rig.force_url)

    return provide


def _for_sim(plan: Plan) -> Plan:
    """Check the plan fits the simulated rig; give it the rig's start pose where it has none."""
    for trial in plan.trials:
        expected = standard_radius_m(trial.surface.name)
        if expected is not None and trial.surface.radius_m != expected:
            raise CliError(
                f"--sim models the {trial.surface.name} with radius {expected} m, but the plan "
                f"says {trial.surface.radius_m} m; drop radius_m from the plan's surface to use --sim",
                exit_code=2,
            )
    if plan.rig.start_pose is None:
        plan = dataclasses.replace(plan, rig=dataclasses.replace(plan.rig, start_pose=SIM_START_POSE))
    return plan


def _dry_run(plan: Plan, out_dir: Path, *, resume: bool, sim: bool) -> None:
    from maneuvers.campaign import trial_status
    from maneuvers.ceilings import approach_model

    console = Console(highlight=False, width=max(Console().width, 110), soft_wrap=True)  # long names
    status = {t.name: trial_status(out_dir, t) for t in plan.trials}  # reads no file when OUT is new
    done = {name for name, s in status.items() if s == "recorded"}
    table = Table(title=escape(f"plan {plan.name}: {len(plan.trials)} trials → {out_dir}"))
    table.add_column("#", justify="right")
    table.add_column("trial", no_wrap=True)
    table.add_column("strokes", justify="right")
    table.add_column("est. s", justify="right")
    table.add_column("/sync/sample", justify="right")
    table.add_column("/maneuver/state", justify="right")
    total_s = 0.0
    samples = 0
    for trial in plan.trials:
        est = plan.estimate(trial)
        skipped = resume and trial.name in done
        if not skipped:
            total_s += est.duration_s
            samples += est.sync_samples
        table.add_row(
            str(trial.index),
            escape(trial.name)
            + (" (recorded: skip)" if skipped else " (marked bad)" if status[trial.name] == "bad" else ""),
            str(trial.profile.stroke_count),
            f"{est.duration_s:.1f}",
            str(est.sync_samples),
            str(est.maneuver_states),
        )
    console.print(table)
    lim = plan.rig.executor.safety
    approach = plan.rig.executor.force.approach_speed_mps
    console.print(
        f"total: {total_s:.0f} s of maneuvers, {samples} sync samples at {plan.rig.frame_rate_hz:g} Hz"
    )
    console.print(
        f"envelope: force ≤ {lim.max_force_n:g} N, speed ≤ {lim.max_speed_mps:g} m/s, "
        f"ω ≤ {lim.max_angular_speed_radps:g} rad/s, approach {approach:g} m/s ≤ "
        f"{approach_model(plan.rig.executor).ceiling_mps:.4f} m/s, workspace {list(lim.workspace_min_m)} … "
        f"{list(lim.workspace_max_m)} m: every parameter checked against its ceiling (docs/safety.md)",
        markup=False,
    )
    from maneuvers.force_sources import precision_of

    rig = plan.rig
    precision = precision_of(rig.force_sensor, rig.controller)
    where = "the simulated rig's, through its URCap port" if sim else (rig.force_url or "no url: set one")
    console.print(
        f"force: regulated on {precision.label} (noise {precision.noise_n:g} N, set-points from "
        f"{precision.min_target_n:g} N, contact above {rig.executor.force.contact_threshold_n:g} N); "
        f"{where}",
        markup=False,
    )
    start = plan.rig.start_pose or (SIM_START_POSE if sim else None)
    if start is None and not all(t.surface.start_pose for t in plan.trials):
        console.print("start pose: read from the arm when each trial starts (its reach is checked then)")
    if done and not resume:
        console.print(f"[yellow]{len(done)} trials are already recorded; a real run needs --resume[/]")
    left = sorted(name for name, s in status.items() if s in ("bad", "unfinished", "partial"))
    if left and not resume:  # check_outputs refuses these without --resume, which sets them aside
        console.print(
            f"[yellow]{len(left)} trials have a file in {escape(str(out_dir))} that is not a completed "
            "trial (marked bad, unfinished or partial); a real run needs --resume, which sets it aside[/]"
        )
    console.print("dry run: nothing moved")


def _report_line(report: TrialReport) -> str:
    name = report.trial.name
    if report.status == "skipped":
        return f"  skipped {name} (already recorded)"
    if report.status == "recorded":
        sync = report.messages.get("/sync/sample", 0)
        cycles = report.result.cycles if report.result else 0
        return f"  recorded {name}: {sync} sync samples, {cycles} control cycles"
    kept = f"kept in {report.path}" if report.path is not None else "nothing recorded"
    if report.status == "interrupted":
        return f"  [red]interrupted[/] {name}: the arm was stopped ({kept})"
    return f"  [red]aborted[/] {name}: {report.message} ({kept})"


def register(app: typer.Typer) -> None:
    """Add the `run` command to the CLI."""

    @app.command("run")
    def run_command(  # noqa: PLR0917  # one parameter per command-line option
        plan_file: Annotated[
            Path,
            typer.Argument(
                metavar="PLAN.toml",
                help="Campaign plan (TOML), e.g. examples/demo_campaign.toml (`slipkit init` writes it).",
            ),
        ],
        sim: Annotated[
            bool,
            typer.Option("--sim", help="Run on the simulated rig: one emulated UR10 + TakkTile per surface."),
        ] = False,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="Output directory (default: the plan's [output] directory)."),
        ] = None,
        dry_run: Annotated[
            bool,
            typer.Option("--dry-run", help="List the trials with durations and sample counts; move nothing."),
        ] = False,
        resume: Annotated[
            bool,
            typer.Option(
                "--resume",
                help="Skip the trials recorded in OUT (the maneuver completed); record the others again.",
            ),
        ] = False,
        yes: Annotated[
            bool,
            typer.Option("--yes", "-y", help="Real rig: do not ask before each surface."),
        ] = False,
        rig_path: Annotated[
            Path | None,
            typer.Option(
                "--rig",
                metavar="RIG.toml",
                help="Rig file: devices, force sensor and mounting, rate, limits; the plan's [rig] and "
                "[rig.safety] keys override it. The merged rig is stored in each trial.",
            ),
        ] = None,
        detector: Annotated[
            str | None, typer.Option("--detector", metavar="SPEC", help=DETECTOR_HELP)
        ] = None,
        model: Annotated[Path | None, typer.Option("--model", metavar="FILE", help=MODEL_HELP)] = None,
        only: Annotated[
            list[str] | None,
            typer.Option(
                "--only",
                metavar="NAME",
                help="Run just this trial of the plan (repeat for several); it must not be recorded "
                "(`slipkit mark OUT/NAME.mcap --bad` to record it again). Its old files are set aside.",
            ),
        ] = None,
        next_trial: Annotated[
            bool,
            typer.Option("--next", help="Run just the plan's first trial not yet recorded in OUT."),
        ] = False,
    ) -> None:
        """Run a campaign plan: surfaces x maneuvers x speeds x forces x repeats, one trial file each.

        Every value is checked against the safety envelope (force limit, speeds, workspace) before
        anything moves. Each trial records the TakkTile, the robot state, /sync/sample and one
        /maneuver/state per control cycle. A trial that does not complete (force limit, protective
        stop, lost connection, an error, Ctrl-C) is kept in OUT/aborted/ and stops the campaign;
        fix the cause and rerun with --resume. A trial marked bad (`slipkit mark --bad`) is not
        recorded: --resume, --only or --next record it again and move its old file to
        OUT/rejected/. Ctrl-C, SIGTERM and SIGHUP stop the arm and set the trial aside (exit status
        130, 143, 129); a second one stops waiting for its file to finish.
        """
        from maneuvers.campaign import CampaignConfig, CampaignRunner, check_outputs
        from maneuvers.plan import load_plan
        from maneuvers.planrig import recorder_rig
        from recorder.rigfile import read_rig
        from slipkit.version import git_revision

        rig_file = read_rig(rig_path) if rig_path is not None else None
        # Under --sim the rig's start pose stands in for a plan's missing one, reach checked.
        plan = load_plan(plan_file, default_start_pose=SIM_START_POSE if sim else None, rig_file=rig_file)
        if sim:
            plan = _for_sim(plan)
        out_dir = out if out is not None else plan.output_dir
        output_directory(out_dir, "--out" if out is not None else "plan.output.directory", create=False)
        selection = _selection(plan, out_dir, only or [], next_trial)
        if dry_run:
            load_detector_options(detector, model)  # checked, not started
            _dry_run(_selected_plan(plan, selection), out_dir, resume=resume, sim=sim)
            return
        todo = check_outputs(plan, out_dir, resume=resume, only=selection)
        rigs = _sim_rigs(plan) if sim else _real_rigs(plan, ask=not yes)
        with contextlib.ExitStack() as stack:
            live = stack.enter_context(live_detector(detector, model))  # one for the whole campaign
            config = CampaignConfig(
                out_dir=out_dir,
                resume=resume,
                source="simulated" if sim else "recorded",
                recorder_rig=recorder_rig(plan, rig_file.config if rig_file is not None else None),
                git_revision=git_revision(),
                detector=live,
                only=selection,
            )
            runner = CampaignRunner(plan, config, rigs)
            _campaign(runner, plan, todo, out_dir)


def _selection(plan: Plan, out_dir: Path, only: list[str], next_trial: bool) -> tuple[str, ...] | None:
    """The trials --only or --next name (None: every pending trial)."""
    from maneuvers.campaign import select_trials
    from maneuvers.review import next_trial as first_left

    if only and next_trial:
        raise CliError("--only and --next exclude each other")
    if only:
        return tuple(t.name for t in select_trials(plan, tuple(only)))  # unknown names: one error
    if not next_trial:
        return None
    trial = first_left(plan, out_dir)
    if trial is None:
        raise CliError(f"every trial of plan {plan.name} is recorded in {out_dir}", exit_code=1)
    return (trial.name,)


def _selected_plan(plan: Plan, selection: tuple[str, ...] | None) -> Plan:
    """The plan with just the selected trials (for the dry run's list)."""
    if selection is None:
        return plan
    return dataclasses.replace(plan, trials=tuple(t for t in plan.trials if t.name in selection))


RETRY = "rerun with --resume"


def _campaign(
    runner: CampaignRunner, plan: Plan, todo: list[TrialSpec], out_dir: Path, *, retry: str = RETRY
) -> None:
    """Run the trials to do and say how the campaign ended (`retry`: how to record the rest)."""
    from maneuvers.campaign import ABORTED_DIR
    from maneuvers.errors import TrialAbortedError

    try:
        reports = _run(runner, todo)
    except Interrupted as exc:
        raise exc.with_message(_interrupted_line(exc, runner, out_dir, retry)) from exc
    except Exception as exc:
        if runner.reports and runner.reports[-1].error:  # the trial it ended, set aside
            raise TrialAbortedError(_failed_line(runner, retry)) from exc  # names where it is now
        raise
    aborted = [r for r in reports if r.status == "aborted"]
    if aborted:
        first = aborted[0]
        kept = (
            f"It is kept in {out_dir / ABORTED_DIR}"
            if first.path is not None
            else "It ended before its recording began: nothing of it was recorded"
        )
        raise TrialAbortedError(
            f"trial {first.trial.name} ended early: {first.message} {kept}; "
            f"{_recorded(runner)} of {len(plan.trials)} trials are recorded. "
            f"Fix the cause, then {retry}."
        )
    _err.print(f"done: {_recorded(runner)} of {len(plan.trials)} trials in {out_dir}")


def _recorded(runner: CampaignRunner) -> int:
    if runner.config.only is not None:  # a selection reports only its own trials: count the files
        from maneuvers.campaign import recorded

        return len(recorded(runner.config.out_dir, runner.plan))
    return sum(r.status in ("recorded", "skipped") for r in runner.reports)


def _interrupted_line(exc: Interrupted, runner: CampaignRunner, out_dir: Path, retry: str) -> str:
    """One line: what the signal stopped and where the campaign stands."""
    total = len(runner.plan.trials)
    last = runner.reports[-1] if runner.reports else None
    what = exc.message
    if last is not None and last.status == "interrupted":
        what += f": trial {last.trial.name} was stopped and is kept in {last.path}"
    return (
        f"{what}; {_recorded(runner)} of {total} trials are recorded in {out_dir}. "
        f"{retry[0].upper()}{retry[1:]} to record the rest."
    )


def _failed_line(runner: CampaignRunner, retry: str) -> str:
    last = runner.reports[-1]
    return (
        f"trial {last.trial.name} failed: {last.error.rstrip('.')}. It is kept in {last.path}; "
        f"{_recorded(runner)} of {len(runner.plan.trials)} trials are recorded. Fix the cause, "
        f"then {retry}."
    )


def _run(runner: CampaignRunner, todo: list[TrialSpec]) -> list[TrialReport]:
    """The campaign with a progress bar; the stop signals go to the runner."""
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=_err, transient=False) as progress:
        task = progress.add_task("trials", total=len(todo))

        def started(trial: TrialSpec) -> None:
            progress.update(task, description=f"{trial.name}")

        def ended(report: TrialReport) -> None:
            progress.console.print(_report_line(report), markup=True)
            if report.status != "skipped":
                progress.advance(task)

        runner.on_start, runner.on_trial = started, ended
        with INTERRUPTS.taken_over(first=runner.interrupt, second=runner.abort):
            return runner.run()
