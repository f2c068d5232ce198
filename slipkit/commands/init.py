"""`slipkit init`: a rig file to fill in and the example campaign plans, in a new working folder."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from slipkit.errors import CliError
from slipkit.outdir import output_directory

_err = Console(stderr=True, highlight=False)


def starter_files() -> dict[str, Path]:
    """What `init` writes (its name under the folder) and the packaged file it copies."""
    from maneuvers.plan import EXAMPLE_PLANS
    from recorder.rigfile import RIG_TEMPLATE

    files = {"rig.toml": RIG_TEMPLATE}
    files.update({f"examples/{p.name}": p for p in sorted(EXAMPLE_PLANS.glob("*.toml"))})
    return files


def write_starter_files(folder: Path) -> list[tuple[Path, bool]]:
    """Copy the starter files into `folder`; an existing file is kept, never overwritten.
    Returns each target and whether it was written."""
    written: list[tuple[Path, bool]] = []
    for name, source in starter_files().items():
        target = folder / name
        if target.exists():
            written.append((target, False))
            continue
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        except OSError as exc:
            raise CliError(f"{target}: cannot write: {exc.strerror or exc}", exit_code=1) from exc
        written.append((target, True))
    return written


def register(app: typer.Typer) -> None:
    """Add the `init` command to the CLI."""

    @app.command("init")
    def init_command(
        folder: Annotated[
            Path,
            typer.Argument(metavar="DIR", help="Folder to set up (default: the current one)."),
        ] = Path(),
    ) -> None:
        """Write rig.toml (the rig file to fill in) and examples/*.toml (the demo and the thesis's
        campaign plans) into DIR, so that the README's commands run there as printed.

        Existing files are kept, never overwritten.
        """
        output_directory(folder, "DIR")
        for target, written in write_starter_files(folder):
            _err.print(f"{'wrote' if written else 'kept (exists)'}: {target}", markup=False)
