"""`slipkit mark TRIAL... --bad|--good [--note TEXT]`: the operator's verdict on finished trials."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from schemas.remote import is_url, local_path
from schemas.writer import PARTIAL_SUFFIX
from slipkit.errors import CliError


def verdict_of(bad: bool, good: bool) -> str:
    """The verdict the flags give; CliError unless exactly one is set."""
    if bad == good:
        raise CliError("give one of --bad or --good" if not bad else "--bad and --good exclude each other")
    return "bad" if bad else "good"


def trial_paths(names: list[str]) -> list[Path]:
    """The local, finished trial files named, all checked before any is rewritten."""
    paths: list[Path] = []
    for name in names:
        if is_url(name):
            raise CliError(f"{name}: only local trial files can be marked (a stored copy is not rewritten)")
        path = local_path(name)
        if name.endswith(PARTIAL_SUFFIX):
            raise CliError(
                f"{name} is an unfinished recording; recover it first (`slipkit recover {name}`)", exit_code=1
            )
        if not path.is_file():
            raise CliError(f"{name}: no such trial file", exit_code=1)
        paths.append(path)
    return paths


def register(app: typer.Typer) -> None:
    """Add the `mark` command to the CLI."""

    @app.command("mark")
    def mark(
        trials: Annotated[
            list[str], typer.Argument(metavar="TRIAL...", help="Finished trial files (.mcap).")
        ],
        bad: Annotated[
            bool, typer.Option("--bad", help="Mark them bad: not recorded for `run`, left out of exports.")
        ] = False,
        good: Annotated[bool, typer.Option("--good", help="Mark them good (undoes --bad).")] = False,
        note: Annotated[str, typer.Option("--note", metavar="TEXT", help="Why, in words.")] = "",
    ) -> None:
        """Mark finished trials good or bad; the verdict is the trial's `review` record.

        Each file is rewritten whole and replaced atomically (every message, record and attachment
        kept). A bad trial does not count as recorded: `slipkit run --resume` or `--only NAME`
        records it again, moving the old file to OUT/rejected/. `slipkit export` skips bad trials
        unless --include-bad.
        """
        from schemas.review import mark_trial  # the reader (polars): not at start-up

        verdict = verdict_of(bad, good)
        out = Console(highlight=False, soft_wrap=True)
        for path in trial_paths(trials):
            review = mark_trial(path, verdict, note)
            out.print(f"marked {path.name} {review.verdict}" + (f": {note}" if note else ""), markup=False)
