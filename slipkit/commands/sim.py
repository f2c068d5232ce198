"""`slipkit sim`: run the simulated rig (emulated UR10 + world feed) until Ctrl-C."""

from __future__ import annotations

import time
from enum import StrEnum
from typing import Annotated

import typer
from rich.console import Console

from schemas.vocabulary import CYLINDER_RADIUS_M, SPHERE_RADIUS_M
from slipkit.interrupts import Interrupted, signal_name

_console = Console(stderr=True, highlight=False)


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
    def sim(
        controller: Annotated[
            ControllerChoice,
            typer.Option(help="Emulated controller: cb3 (3.15.7, 125 Hz) or e-series (5.11.1, 500 Hz)."),
        ] = ControllerChoice.CB3,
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
    ) -> None:
        """Run the simulated rig until Ctrl-C (or SIGTERM, SIGHUP): RTDE 30004, dashboard 29999,
        script 30001-30003, world feed 30210, fault hooks 30211, all on HOST."""
        from sim.errors import SimError
        from sim.launcher import SimRig, SimRigConfig
        from sim.rig import require_loopback

        address = require_loopback(host)
        config = SimRigConfig(host=address, controller=controller.value, surface=surface.value,
                              seed=seed, lifetime_s=lifetime_s)  # fmt: skip
        rig = SimRig(config)
        try:  # not `with`: Ctrl-C (or SIGTERM, SIGHUP) while it starts must stop it too
            rig.start()
            _console.print(f"simulated rig running: {controller.value} on {rig.host}, "
                           f"surface {surface.value}, seed {seed}")  # fmt: skip
            _console.print(f"  robot:    {rig.robot_url}   (ur-rtde: RTDEReceiveInterface({rig.host!r}))")
            _console.print(f"  takktile: {rig.takktile_url}")
            _console.print(
                f"  faults:   {rig.host}:30211 (drop, stall S, protective-stop, clear, reset, status)"
            )
            _console.print("press Ctrl-C to stop")
            while rig.alive:
                time.sleep(0.2)
        except Interrupted as exc:  # the way to stop it: exit status 0
            _console.print(f"stopping ({signal_name(exc.signum)})")
            return
        finally:
            rig.stop()
        raise SimError(
            f"The simulated rig on {address} exited unexpectedly (lifetime {lifetime_s:.0f} s); "
            "run with -v for its log."
        )
