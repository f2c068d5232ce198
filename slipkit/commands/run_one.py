"""`slipkit run-one PLAN.toml --surface NAME --kind KIND …`: one maneuver by hand, recorded as a
trial of the plan (its rig, envelope, surface start pose and output directory), through the same
runner as `slipkit run`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from slipkit.commands.run import SIM_START_POSE, _campaign, _dry_run, _for_sim, _real_rigs, _sim_rigs
from slipkit.errors import CliError
from slipkit.outdir import output_directory

if TYPE_CHECKING:
    from maneuvers.oneoff import ManualKind, ManualManeuver

KINDS = ("asterisk", "pendulum", "static")
#: The options each kind takes besides --force and --repeats (anything else is a usage error).
KIND_OPTIONS = {
    "asterisk": ("--speed", "--directions", "--stroke-length", "--pauses"),
    "pendulum": ("--angular-speed", "--amplitude", "--swings", "--pauses"),
    "static": ("--hold",),
}
REQUIRED = {"asterisk": "--speed", "pendulum": "--angular-speed", "static": "--hold"}
PAUSE_FIELDS = ("pause_before_s", "pause_turn_s", "pause_between_s", "pause_after_s")


def parse_directions(text: str) -> tuple[str | float, ...]:
    """``primary``, ``primary,oblique``, ``0,45,90`` (degrees) or a mix."""
    out: list[str | float] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            out.append(float(part))
        except ValueError:
            out.append(part)  # a set name: the plan loader names the sets if it is none
    return tuple(out)


def parse_pauses(text: str) -> dict[str, float]:
    """``BEFORE,TURN,BETWEEN,AFTER`` in s → the plan entry's pause keys."""
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if len(values) != len(PAUSE_FIELDS):
        raise CliError(f"--pauses: expected 4 numbers BEFORE,TURN,BETWEEN,AFTER (s), got {text!r}")
    return dict(zip(PAUSE_FIELDS, values, strict=True))


def manual_maneuver(kind: str, force_n: float, repeats: int, options: dict[str, Any]) -> ManualManeuver:
    """The maneuver the command line describes; `options` maps each option (``--speed``) to its
    value or None. Only the options' fit to the kind is checked here; the values, by the plan
    loader (`maneuvers.oneoff.one_trial_plan`)."""
    from maneuvers.oneoff import ManualManeuver

    if kind not in KINDS:
        raise CliError(f"--kind: {kind!r} is not one of {', '.join(KINDS)}")
    given = [name for name, value in options.items() if value is not None]
    stray = [name for name in given if name not in KIND_OPTIONS[kind]]
    if stray:
        raise CliError(
            f"{stray[0]} does not apply to --kind {kind} (it takes {', '.join(KIND_OPTIONS[kind])})"
        )
    if REQUIRED[kind] not in given:
        raise CliError(f"--kind {kind} needs {REQUIRED[kind]}")
    pauses = parse_pauses(options["--pauses"]) if options.get("--pauses") is not None else {}
    directions = options.get("--directions")
    typed: ManualKind = "asterisk" if kind == "asterisk" else "pendulum" if kind == "pendulum" else "static"
    return ManualManeuver(
        kind=typed,
        force_n=force_n,
        repeats=repeats,
        speed_mps=options.get("--speed"),
        directions=parse_directions(directions) if directions is not None else None,
        stroke_length_m=options.get("--stroke-length"),
        angular_speed_radps=options.get("--angular-speed"),
        amplitude_rad=options.get("--amplitude"),
        swings=options.get("--swings"),
        hold_s=options.get("--hold"),
        **pauses,
    )


def register(app: typer.Typer) -> None:
    """Add the `run-one` command to the CLI."""

    @app.command("run-one")
    def run_one_command(  # noqa: PLR0917  # one parameter per command-line option
        plan_file: Annotated[
            Path, typer.Argument(metavar="PLAN.toml", help="Campaign plan: its rig, envelope and surfaces.")
        ],
        surface: Annotated[
            str, typer.Option("--surface", metavar="NAME", help="One of the plan's surfaces.")
        ],
        kind: Annotated[str, typer.Option("--kind", metavar="KIND", help="asterisk, pendulum or static.")],
        force: Annotated[float, typer.Option("--force", metavar="N", help="Normal-force set-point [N].")],
        speed: Annotated[
            float | None, typer.Option("--speed", metavar="M/S", help="asterisk: stroke speed [m/s].")
        ] = None,
        directions: Annotated[
            str | None,
            typer.Option(
                "--directions",
                metavar="SET|DEG,…",
                help="asterisk: primary, oblique, all, or angles in degrees (default primary,oblique).",
            ),
        ] = None,
        stroke_length: Annotated[
            float | None, typer.Option("--stroke-length", metavar="M", help="asterisk: stroke length [m].")
        ] = None,
        angular_speed: Annotated[
            float | None,
            typer.Option("--angular-speed", metavar="RAD/S", help="pendulum: angular speed [rad/s]."),
        ] = None,
        amplitude: Annotated[
            float | None, typer.Option("--amplitude", metavar="RAD", help="pendulum: amplitude [rad].")
        ] = None,
        swings: Annotated[int | None, typer.Option("--swings", metavar="N", help="pendulum: swings.")] = None,
        hold: Annotated[float | None, typer.Option("--hold", metavar="S", help="static: hold [s].")] = None,
        pauses: Annotated[
            str | None,
            typer.Option(
                "--pauses", metavar="B,T,BW,A", help="Pauses before, at each turn, between, after [s]."
            ),
        ] = None,
        repeats: Annotated[int, typer.Option("--repeats", metavar="N", help="Trials to record.")] = 1,
        sim: Annotated[bool, typer.Option("--sim", help="Run on the simulated rig.")] = False,
        out: Annotated[
            Path | None,
            typer.Option("--out", help="Output directory (default: the plan's [output] directory)."),
        ] = None,
        dry_run: Annotated[
            bool, typer.Option("--dry-run", help="List the trial(s) with durations; move nothing.")
        ] = False,
        yes: Annotated[bool, typer.Option("--yes", "-y", help="Real rig: do not ask first.")] = False,
        rig_path: Annotated[
            Path | None,
            typer.Option("--rig", metavar="RIG.toml", help="Rig file under the plan's [rig] (as for `run`)."),
        ] = None,
    ) -> None:
        """Record one maneuver by hand as a trial of the plan (named manual-STAMP-…).

        The maneuver runs on the plan's surface with its start pose, the plan's rig and safety
        envelope, and is checked exactly as the same values in the plan file would be.
        """
        from maneuvers.campaign import CampaignConfig, CampaignRunner, check_outputs
        from maneuvers.oneoff import one_trial_plan
        from maneuvers.plan import load_plan
        from maneuvers.planrig import recorder_rig
        from recorder.rigfile import read_rig
        from slipkit.version import git_revision

        options = {
            "--speed": speed,
            "--directions": directions,
            "--stroke-length": stroke_length,
            "--angular-speed": angular_speed,
            "--amplitude": amplitude,
            "--swings": swings,
            "--hold": hold,
            "--pauses": pauses,
        }
        maneuver = manual_maneuver(kind, force, repeats, options)
        rig_file = read_rig(rig_path) if rig_path is not None else None
        base = load_plan(plan_file, default_start_pose=SIM_START_POSE if sim else None, rig_file=rig_file)
        plan = one_trial_plan(base, surface, maneuver)
        if sim:  # the one-off alone: the plan's other surfaces need not fit the simulated rig
            plan = _for_sim(plan)
        out_dir = out if out is not None else plan.output_dir
        output_directory(out_dir, "--out" if out is not None else "plan.output.directory", create=False)
        if dry_run:
            _dry_run(plan, out_dir, resume=False, sim=sim)
            return
        todo = check_outputs(plan, out_dir, resume=False)
        rigs = _sim_rigs(plan) if sim else _real_rigs(plan, ask=not yes)
        config = CampaignConfig(
            out_dir=out_dir,
            source="simulated" if sim else "recorded",
            recorder_rig=recorder_rig(plan, rig_file.config if rig_file is not None else None),
            git_revision=git_revision(),
        )
        _campaign(
            CampaignRunner(plan, config, rigs), plan, todo, out_dir, retry="run `slipkit run-one` again"
        )
