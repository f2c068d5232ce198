"""`slipkit sim`: run the simulated rig (emulated UR10 + world feed) until Ctrl-C, or replay a trial."""

from __future__ import annotations

import time
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

from schemas.vocabulary import CYLINDER_RADIUS_M, SPHERE_RADIUS_M
from slipkit.interrupts import Interrupted, signal_name

if TYPE_CHECKING:
    from sim.controller.controller import Generation
    from sim.launcher import SimRig

_console = Console(stderr=True, highlight=False)
_POLL_S = 0.2


class ControllerChoice(StrEnum):
    CB3 = "cb3"
    E_SERIES = "e-series"


class SurfaceChoice(StrEnum):
    PLANAR = "planar"
    SPHERE = "sphere"
    CYLINDER_X = "cylinder-x"
    CYLINDER_Y = "cylinder-y"


def register(app: typer.Typer) -> None:
    """Add the `sim` command to the CLI."""

    @app.command("sim")
    def sim(  # noqa: PLR0917  # one parameter per command-line option
        controller: Annotated[
            ControllerChoice | None,
            typer.Option(
                help="Emulated controller: cb3 (3.15.7, 125 Hz) or e-series (5.11.1, 500 Hz) "
                "[default: cb3; with --replay, the trial's]."
            ),
        ] = None,
        surface: Annotated[
            SurfaceChoice,
            typer.Option(
                help=f"Surface under the fingertip: planar, sphere (r {SPHERE_RADIUS_M * 1000:.1f} mm) "
                f"or cylinder (r {CYLINDER_RADIUS_M * 1000:.1f} mm) with its axis along the sensor's x or y."
            ),
        ] = SurfaceChoice.PLANAR,
        host: Annotated[
            str,
            typer.Option(
                help="Loopback address to serve on (127.0.0.1, 127.0.0.2, ...); "
                "ur-rtde's ports are fixed, so side-by-side rigs need distinct addresses."
            ),
        ] = "127.0.0.1",
        seed: Annotated[int, typer.Option(help="Seed of the world model (texture, noise, drift).")] = 0,
        lifetime_s: Annotated[
            float, typer.Option("--lifetime-s", help="Stop by itself after this many seconds.")
        ] = 86400.0,
        replay: Annotated[
            Path | None,
            typer.Option(
                "--replay",
                metavar="TRIAL",
                help="Serve this recorded trial instead of the world model: the arm's recorded state "
                "over RTDE, the barometers' recorded counts to takktile://sim (surface and seed unused); "
                "the arm accepts no program. Exits when the trial ends.",
            ),
        ] = None,
        loop: Annotated[
            bool, typer.Option("--loop", help="With --replay: play the trial again and again until Ctrl-C.")
        ] = False,
    ) -> None:
        """Run the simulated rig until Ctrl-C (or SIGTERM, SIGHUP): RTDE 30004, dashboard 29999,
        script 30001-30003, world feed 30210, fault hooks 30211, all on HOST. With --replay, the
        rig plays a recorded trial back as if it were live."""
        from sim.errors import SimError
        from sim.launcher import SimRig, SimRigConfig
        from sim.rig import require_loopback
        from slipkit.errors import CliError

        address = require_loopback(host)
        if loop and replay is None:
            raise CliError("--loop replays a trial again and again: give the trial with --replay TRIAL")
        generation: Generation = "e-series" if controller == ControllerChoice.E_SERIES else "cb3"
        if replay is not None and controller is None:
            from sim.replay_trial import RecordedTrial  # polars: only a replay needs it

            generation = "e-series" if RecordedTrial.load(replay).e_series else "cb3"
        config = SimRigConfig(host=address, controller=generation, surface=surface.value,
                              seed=seed, lifetime_s=lifetime_s, replay=replay, loop=loop)  # fmt: skip
        rig = SimRig(config)
        try:  # not `with`: Ctrl-C (or SIGTERM, SIGHUP) while it starts must stop it too
            rig.start()
            if replay is not None:
                _console.print(f"replay rig running: {generation} on {rig.host}, trial {replay}"
                               f"{' (looping)' if loop else ''}")  # fmt: skip
            else:
                _console.print(f"simulated rig running: {generation} on {rig.host}, "
                               f"surface {surface.value}, seed {seed}")  # fmt: skip
            _console.print(f"  robot:    {rig.robot_url}   (ur-rtde: RTDEReceiveInterface({rig.host!r}))")
            _console.print(f"  takktile: {rig.takktile_url}")
            _console.print(
                f"  faults:   {rig.host}:30211 (drop, stall S, protective-stop, clear, reset, status)"
            )
            _console.print("press Ctrl-C to stop")
            if _run(rig, replay=replay is not None and not loop):
                return
        except Interrupted as exc:  # the way to stop it: exit status 0
            _console.print(f"stopping ({signal_name(exc.signum)})")
            return
        finally:
            rig.stop()
        raise SimError(
            f"The simulated rig on {address} exited unexpectedly (lifetime {lifetime_s:.0f} s); "
            "run with -v for its log."
        )


def _run(rig: SimRig, *, replay: bool) -> bool:
    """Wait while the rig runs; True when a replay's trial ended (the rig holds its last state)."""
    while rig.alive:
        time.sleep(_POLL_S)
        if replay:
            status = rig.replay_status() or {}
            if status.get("finished"):
                _console.print(
                    f"replay finished: the trial's {status.get('duration_s', 0.0):.2f} s were served"
                )
                return True
    return False
