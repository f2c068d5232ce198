"""The label-rule options `slipkit label` and `slipkit export` share, and the config they build."""

from __future__ import annotations

from typing import Annotated

import typer

from labeller.config import LabelConfig

SlipSpeed = Annotated[float, typer.Option(help="Slip above this tangential speed [m/s].")]
SlipOmega = Annotated[float, typer.Option(help="Slip above this |angular speed| about the normal [rad/s].")]
InvalidSpeed = Annotated[
    float, typer.Option(help="Samples at or above this tangential speed are invalid [m/s].")
]
ContactForce = Annotated[float, typer.Option(help="Samples below this normal force are out of contact [N].")]
IncludeAborted = Annotated[
    bool,
    typer.Option(
        "--include-aborted",
        help="Also read the aborted/ and rejected/ folders of the directories given (where "
        "`slipkit run` sets interrupted and refused trials aside); naming such a folder or file "
        "reads it anyway.",
    ),
]


def label_config(
    slip_speed: float, slip_omega: float, invalid_speed: float, contact_force: float
) -> LabelConfig:
    """The label rule from the command-line thresholds."""
    return LabelConfig(
        slip_speed_mps=slip_speed,
        slip_omega_radps=slip_omega,
        invalid_speed_mps=invalid_speed,
        contact_force_n=contact_force,
    )
