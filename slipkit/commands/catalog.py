"""`slipkit catalog`: one Parquet row per trial file, updated incrementally, for polars or DuckDB."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from slipkit.commands.label_options import IncludeAborted
from slipkit.errors import CliError


def register(app: typer.Typer) -> None:
    @app.command("catalog")
    def catalog(
        inputs: Annotated[
            list[str],
            typer.Argument(
                metavar="TRIALS",
                help="Trial files or folders (searched recursively, but for their aborted/ and "
                "rejected/ folders), as paths or fsspec URLs (s3://bucket/prefix).",
            ),
        ],
        output: Annotated[
            Path,
            typer.Option(
                "--output",
                "-o",
                help="The catalogue (.parquet). If it exists it is updated: only new or changed "
                "files are read, rows of files gone from a folder given are dropped.",
            ),
        ],
        *,
        rebuild: Annotated[
            bool, typer.Option("--rebuild", help="Read every file again, ignoring the existing catalogue.")
        ] = False,
        include_aborted: IncludeAborted = False,
    ) -> None:
        """Catalogue trial files: metadata, counts, duration, health, size, SHA-256 and URL per trial.

        Query it with polars (pl.read_parquet) or DuckDB, or pick trials for a dataset with
        `slipkit export --catalog FILE --where "surface = 'sphere' and speed_mps >= 0.075"`.
        """
        from labeller.catalog import build_catalog, read_catalog, write_catalog

        if output.suffix != ".parquet":
            raise CliError(f"--output {output}: a catalogue is a .parquet file", exit_code=2)
        if output.exists() and not output.is_file():
            raise CliError(f"--output {output} exists and is not a file", exit_code=2)
        previous = read_catalog(output) if output.exists() and not rebuild else None
        status = Console(stderr=True, highlight=False)
        with Progress(
            TextColumn("{task.description:<10}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[item]}"),
            TimeElapsedColumn(),
            console=status,
        ) as progress:
            task = progress.add_task("catalogue", total=None, item="")

            def advance(url: str, done: int, total: int) -> None:
                progress.update(task, completed=done, total=total, item=url.rsplit("/", 1)[-1])

            result = build_catalog(inputs, previous, include_set_aside=include_aborted, progress=advance)
        if result.frame.height == 0:
            raise CliError(f"no trial files (*.mcap) found in {', '.join(inputs)}")
        write_catalog(result.frame, output)
        unhealthy = result.frame.filter(~result.frame["healthy"].fill_null(False)).height
        aside = f", {result.set_aside} set aside (aborted/, rejected/)" if result.set_aside else ""
        Console(highlight=False).print(
            f"{output}: {result.frame.height} trials ({unhealthy} not healthy); read {result.read}, "
            f"unchanged {result.reused}, removed {result.removed}{aside}",
            markup=False,
            soft_wrap=True,
        )
