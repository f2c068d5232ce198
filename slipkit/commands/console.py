"""`slipkit console [PLAN.toml]`: the operator's terminal for a collection session."""

from __future__ import annotations

import contextlib
import logging
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from slipkit.detection import DETECTOR_HELP, MODEL_HELP, live_detector
from slipkit.detection import load as load_detector_options
from slipkit.errors import CliError
from slipkit.interrupts import INTERRUPTS, Interrupted
from slipkit.outdir import output_directory

if TYPE_CHECKING:  # imported where used: `slipkit --help` skips them
    from maneuvers.campaign import RigProvider
    from maneuvers.jog import JogConfig
    from maneuvers.plan import Plan
    from slipkit.console.controller import ConsoleController

DEFAULT_OUT = Path("console-out")
LOG_NAME = "console.log"  # in the output directory: what the session logged while the screen ran


def register(app: typer.Typer) -> None:
    """Add the `console` command to the CLI."""

    @app.command("console")
    def console_command(  # noqa: PLR0917  # one parameter per command-line option
        plan_file: Annotated[
            Path | None,
            typer.Argument(
                metavar="PLAN.toml",
                help="Campaign plan (TOML) whose trials `next` records and whose start poses `teach` "
                "writes. Without one: the shipped demo plan, read-only (no teach).",
            ),
        ] = None,
        sim: Annotated[
            bool,
            typer.Option("--sim", help="Drive the simulated rig (one emulated UR10 + TakkTile per surface)."),
        ] = False,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="Output directory (default: the plan's [output] directory)."),
        ] = None,
        rig_path: Annotated[
            Path | None,
            typer.Option("--rig", metavar="RIG.toml", help="Rig file; the plan's [rig] keys override it."),
        ] = None,
        detector: Annotated[
            str | None, typer.Option("--detector", metavar="SPEC", help=DETECTOR_HELP)
        ] = None,
        model: Annotated[Path | None, typer.Option("--model", metavar="FILE", help=MODEL_HELP)] = None,
        jog_speed: Annotated[
            float,
            typer.Option(
                "--jog-speed",
                metavar="MM/S",
                help="Speed of a held jog key; at most the approach-speed ceiling (docs/safety.md).",
            ),
        ] = 5.0,
        jog_step: Annotated[
            float, typer.Option("--jog-step", metavar="MM", help="Distance of one jog step (key m).")
        ] = 1.0,
    ) -> None:
        """The operator's console: jog and teach the rig, run maneuvers by hand or from the plan,
        keep or reject each trial.

        Keys: arrows jog x/y, PgUp/PgDn z (held: slow motion that stops when the key is released;
        m: small steps instead); Esc stops the arm and a running trial; t teaches the pose as the
        surface's start pose (into PLAN.toml, comments kept); o runs one maneuver from a form; n
        the plan's next unrecorded trial; k keeps, b marks bad (with a note), r re-records the last
        trial (the old file kept in OUT/rejected/); s opens the next surface; q quits. Every action
        is also a command: `slipkit teach`, `slipkit mark`, `slipkit run --only/--next`,
        `slipkit run-one`. Closing the terminal stops the arm.
        """
        from maneuvers.plan import EXAMPLE_PLANS
        from recorder.rigfile import read_rig
        from slipkit.console.controller import ConsoleConfig, ConsoleController, plan_loader
        from slipkit.version import git_revision

        if not sim and plan_file is None:
            raise CliError(
                "the real rig needs a plan (PLAN.toml) naming its devices; or pass --sim", exit_code=2
            )
        rig_file = read_rig(rig_path) if rig_path is not None else None
        source = plan_file if plan_file is not None else EXAMPLE_PLANS / "demo_campaign.toml"
        load = plan_loader(source, sim=sim, rig_file=rig_file)
        plan = load()  # errors now, before the screen takes the terminal
        jog = _jog_config(jog_speed, jog_step, plan)
        load_detector_options(detector, model)  # checked before the screen starts (not started)
        if not (sys.stdin.isatty() and sys.stderr.isatty()):  # Textual reads stdin, draws on stderr
            raise CliError("the console needs a terminal (its input and its screen are not one)", exit_code=2)
        out_dir = out if out is not None else (plan.output_dir if plan_file is not None else DEFAULT_OUT)
        output_directory(out_dir, "--out" if out is not None else "plan.output.directory")
        config = ConsoleConfig(
            plan_path=plan_file,
            out_dir=out_dir,
            sim=sim,
            rig_file=rig_file,
            git_revision=git_revision(),
            jog=jog,
        )
        with contextlib.ExitStack() as stack:
            live = stack.enter_context(live_detector(detector, model))
            controller = ConsoleController(config, load=load, rigs=_rigs(sim), detector=live)
            _run_app(controller, title=_title(plan.name, source, sim), log=out_dir / LOG_NAME)
        typer.echo(f"console log: {out_dir / LOG_NAME}", err=True)


def _jog_config(speed_mmps: float, step_mm: float, plan: Plan) -> JogConfig:
    """The jog's speed and step, checked against the plan's envelope before the screen starts."""
    from maneuvers.errors import ManeuverError
    from maneuvers.jog import JogConfig, check_jog

    try:
        config = JogConfig(speed_mps=speed_mmps / 1e3, step_m=step_mm / 1e3)
        check_jog(config, plan.rig.executor)
    except ManeuverError as exc:
        raise CliError(f"--jog-speed/--jog-step: {exc}", exit_code=2) from exc
    return config


def _rigs(sim: bool) -> Callable[[Plan], RigProvider]:
    """Each surface's rig: a simulated one started for it, or the plan's devices (the operator
    mounts the surface; the console asks)."""
    from slipkit.commands.run import _real_rigs, _sim_rigs

    if sim:
        return lambda plan: _sim_rigs(plan, announce=False)
    return lambda plan: _real_rigs(plan, ask=False)


def _title(plan: str, source: Path, sim: bool) -> str:
    rig = "simulated" if sim else "REAL RIG"
    return f"slipkit console · plan {plan} · {rig}"


@contextlib.contextmanager
def _logging_to(path: Path) -> Iterator[None]:
    """The log goes to `path` while the screen owns the terminal (a line on stderr would tear
    it); the levels stay as `-v` set them."""
    root = logging.getLogger()
    saved = root.handlers[:]
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.handlers = [handler]
    try:
        yield
    finally:
        root.handlers = saved
        handler.close()


def _run_app(controller: ConsoleController, *, title: str, log: Path) -> None:
    """The screen, with the stop signals (SIGHUP: the terminal closed) stopping the arm first."""
    from slipkit.console.app import ConsoleApp

    app = ConsoleApp(controller, title=title)
    signalled: list[Interrupted] = []

    def first(exc: Interrupted) -> None:
        signalled.append(exc)
        controller.stop()  # the jog and a running trial: before anything else
        app.exit()

    with _logging_to(log), INTERRUPTS.taken_over(first=first, second=controller.stop):
        try:
            app.run()
        finally:
            controller.close()  # the trial finished and set aside, the jogger and the rig closed
    if signalled:
        raise signalled[0].with_message(f"{signalled[0].message}: the arm was stopped")
