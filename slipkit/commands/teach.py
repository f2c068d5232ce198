"""`slipkit teach PLAN.toml --surface NAME`: store the arm's pose as that surface's start pose."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from slipkit.errors import CliError

if TYPE_CHECKING:
    from maneuvers.arm import Vector6

#: How long an unreachable or silent controller may keep `teach` waiting, per step (s).
ROBOT_TIMEOUT_S = 1.0


def parse_pose(text: str, option: str = "--pose") -> Vector6:
    """``X,Y,Z,RX,RY,RZ`` (m, rad; brackets and spaces allowed) → 6 finite numbers."""
    parts = [p.strip() for p in text.strip().strip("[]").split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise CliError(f"{option}: expected 6 numbers X,Y,Z,RX,RY,RZ (m, rad), got {text!r}")
    return (values[0], values[1], values[2], values[3], values[4], values[5])


def read_tcp_pose(robot_url: str, *, timeout_s: float = ROBOT_TIMEOUT_S) -> Vector6:
    """The arm's current TCP pose (``actual_TCP_pose``, base frame) over RTDE (ur-rtde's
    RTDEReceiveInterface); a `recorder` error if the controller cannot be reached in time."""
    from recorder.errors import DeviceNotFoundError
    from recorder.ur import RobotConfig, RobotReceiver
    from slipkit.devices import parse_robot_url

    host = parse_robot_url(robot_url)
    config = RobotConfig(host=host, connect_timeout_s=timeout_s, first_sample_timeout_s=timeout_s)
    with RobotReceiver(config) as receiver:
        sample = receiver.read(round(timeout_s * 1000))
    if sample is None:
        raise DeviceNotFoundError(f"the UR controller at {host} sent no pose within {timeout_s:g} s")
    return sample.tcp_pose


def _pose_text(pose: Vector6) -> str:
    return "[" + ", ".join(repr(v) for v in pose) + "]"


def register(app: typer.Typer) -> None:
    """Add the `teach` command to the CLI."""

    @app.command("teach")
    def teach_command(
        plan_file: Annotated[Path, typer.Argument(metavar="PLAN.toml", help="Campaign plan (TOML) to edit.")],
        surface: Annotated[
            str, typer.Option("--surface", metavar="NAME", help="The plan's surface to teach (e.g. planar).")
        ],
        pose: Annotated[
            str | None,
            typer.Option(
                "--pose",
                metavar="X,Y,Z,RX,RY,RZ",
                help="The start pose (m, rad; base frame), instead of reading the arm's.",
            ),
        ] = None,
        robot: Annotated[
            str | None,
            typer.Option(
                "--robot", metavar="ur://HOST", help="The arm to read (default: the plan's [rig] robot)."
            ),
        ] = None,
        rig_path: Annotated[
            Path | None,
            typer.Option(
                "--rig",
                metavar="RIG.toml",
                help="Rig file under the plan's [rig], as for `slipkit run --rig` (its robot, limits).",
            ),
        ] = None,
    ) -> None:
        """Store a surface's start pose in the plan: the arm's current TCP pose, or --pose.

        Jog the fingertip a few mm above the mounted surface, then run this: the pose is written as
        the surface's start_pose (overriding [rig] start_pose for its trials), the rest of the file,
        comments included, left as it was. A pose the plan would refuse (outside its workspace, a
        stroke out of reach) is refused and the file is not changed.
        """
        from maneuvers.plan import load_plan
        from maneuvers.planedit import rounded_pose, set_start_pose, surface_names
        from recorder.rigfile import read_rig

        given = parse_pose(pose) if pose is not None else None
        rig_file = read_rig(rig_path) if rig_path is not None else None
        plan = load_plan(plan_file, rig_file=rig_file)  # unreadable or invalid: refused before the arm
        names = surface_names(plan_file)
        if surface not in names:
            raise CliError(
                f"--surface: the plan lists no surface {surface!r}; its surfaces: {', '.join(names)}"
            )
        taught = given if given is not None else read_tcp_pose(robot or plan.rig.robot_url)
        set_start_pose(plan_file, surface, taught, rig_file=rig_file)
        typer.echo(f"taught {surface}: start_pose = {_pose_text(rounded_pose(taught))} → {plan_file}")
