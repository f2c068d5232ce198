"""`slipkit export`: label, window, balance and split trials into a dataset (Parquet, .npy, .mat)."""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Annotated, Self

import polars as pl
import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from labeller.cluster import ClusterConfig
from labeller.config import Balance, ExportConfig, Format, Holdout, NpyLayout, WindowConfig
from labeller.pipeline import ExportResult, export_dataset
from slipkit.commands.label_options import (
    ContactForce,
    IncludeAborted,
    InvalidSpeed,
    SlipOmega,
    SlipSpeed,
    label_config,
)
from slipkit.errors import CliError

_FORMAT_ALIASES = {"npz": Format.NPY}


def parse_split(text: str) -> tuple[float, float, float]:
    """`0.8,0.1,0.1` -> (0.8, 0.1, 0.1)."""
    try:
        parts = tuple(float(p) for p in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise CliError(f"--split takes three fractions train,val,test such as 0.8,0.1,0.1, got {text!r}")
    return parts[0], parts[1], parts[2]


def parse_formats(text: str) -> tuple[Format, ...]:
    """`parquet,npy,mat` -> formats (npz is accepted for npy)."""
    out: list[Format] = []
    for name in (p.strip().lower() for p in text.split(",") if p.strip()):
        if name in _FORMAT_ALIASES:
            out.append(_FORMAT_ALIASES[name])
            continue
        try:
            out.append(Format(name))
        except ValueError:
            raise CliError(f"--format: unknown format {name!r}; use parquet, npy (or npz), mat") from None
    return tuple(dict.fromkeys(out))


class RichProgress:
    """A rich progress bar per export phase, on stderr."""

    def __init__(self, console: Console) -> None:
        self._progress = Progress(
            TextColumn("{task.description:<10}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[item]}"),
            TimeElapsedColumn(),
            console=console,
            transient=False,
        )
        self._task: TaskID | None = None

    def __enter__(self) -> Self:
        self._progress.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._progress.stop()

    def start(self, phase: str, total: int) -> None:
        self._task = self._progress.add_task(phase, total=total, item="")

    def advance(self, item: str) -> None:
        if self._task is not None:
            self._progress.update(self._task, advance=1, item=item)


def render(result: ExportResult, console: Console, where: str | None = None) -> None:
    """The per-split counts of an export (written to `where`: its directory, or the URL uploaded to)."""
    table = Table(title=f"dataset {where or result.root}", show_edge=False, header_style="bold")
    for column in ("split", "trials", "no slip", "slip", "fraction of windows", "fraction of trials"):
        table.add_column(column, justify="left" if column == "split" else "right")
    for split, stats in result.card["splits"].items():
        table.add_row(
            split,
            str(stats["trials"]),
            str(stats["windows"]["no_slip"]),
            str(stats["windows"]["slip"]),
            f"{stats['fraction_of_windows']:.3f}",
            f"{stats['fraction_of_trials']:.3f}",
        )
    console.print(table)
    card = result.card
    how = " (resampled)" if card["resampled"] else ""
    invalid = card["invalid_samples"]["total"]
    console.print(
        f"frame rate {card['frame_rate_hz']:g} Hz{how}: a window of {card['config']['window']['length']} "
        f"samples lasts {card['window_s']:g} s; invalid samples (never inside a window): {invalid}",
        soft_wrap=True,
    )


@dataclass(frozen=True)
class Selection:
    """The trials an export reads: its inputs, or a catalogue's rows (checked against their files)."""

    inputs: list[str]
    rows: pl.DataFrame | None = None


def select_inputs(inputs: list[str], catalog: Path | None, where: str | None) -> Selection:
    """TRIALS as given, or the catalogue's rows matching --where (refused if a file changed since)."""
    if catalog is None:
        if where is not None:
            raise CliError("--where filters a catalogue: give --catalog FILE too", exit_code=2)
        if not inputs:
            raise CliError("give trial files or folders, or --catalog FILE", exit_code=2)
        return Selection(inputs)
    if inputs:
        raise CliError("give either TRIALS or --catalog, not both", exit_code=2)
    from labeller.catalog import check_unchanged, query, read_catalog

    rows = query(read_catalog(catalog), where)
    if rows.height == 0:
        raise CliError(f"no catalogued trial matches {where!r}" if where else f"{catalog} lists no trials")
    return Selection(check_unchanged(rows), rows)


def export_to(
    chosen: Selection,
    output: str,
    config: ExportConfig,
    progress: RichProgress,
    cluster: ClusterConfig | None = None,
) -> ExportResult:
    """Export locally, or into a scratch folder then upload it to a URL (the card last); the
    per-trial pass on a Dask cluster when one is given."""
    from labeller.catalog import check_hashes
    from labeller.errors import CatalogError
    from schemas.remote import is_url, local_path, occupied_destination, upload_dataset

    def exported(target: Path) -> ExportResult:
        if cluster is None:
            result = export_dataset(chosen.inputs, target, config, progress)
        else:
            from labeller.cluster import cluster_executor

            with cluster_executor(cluster) as executor:
                result = export_dataset(chosen.inputs, target, config, progress, executor)
        if chosen.rows is not None:
            try:
                check_hashes(chosen.rows, ((t["file"], t["sha256"]) for t in result.card["trials"]))
            except CatalogError:
                shutil.rmtree(target, ignore_errors=True)  # never leave a dataset of unverified rows
                raise
        return result

    if not is_url(output):
        return exported(local_path(output))
    occupied = occupied_destination(output, last="card.json")
    if occupied == "an incomplete dataset":
        raise CliError(
            f"{output} holds an incomplete dataset (no card.json: an upload that failed); "
            "delete it, or choose a new dataset location"
        )
    if occupied is not None:  # a file, or a finished dataset
        raise CliError(f"{output} already holds files; choose a new dataset location or remove the old one")
    with tempfile.TemporaryDirectory(prefix="slipkit-export-") as scratch:
        result = exported(Path(scratch) / "dataset")
        upload_dataset(result.root, output, last="card.json")
    return result


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        inputs: Annotated[
            list[str] | None,
            typer.Argument(
                metavar="TRIALS",
                help="Trial files (.mcap) or directories searched recursively (but for their "
                "aborted/ and rejected/ folders; see --include-aborted), as paths or fsspec URLs "
                "(s3://bucket/prefix). Or none, with --catalog.",
            ),
        ] = None,
        *,
        output: Annotated[
            str,
            typer.Option(
                "--output",
                "-o",
                help="Dataset directory to create (must be new or empty), or a URL (s3://…) it is "
                "uploaded to (card.json last: a dataset without it is incomplete).",
            ),
        ],
        catalog: Annotated[
            Path | None,
            typer.Option(
                "--catalog",
                help="Take the trials from a catalogue (`slipkit catalog`) instead of TRIALS; a row "
                "whose file changed since it was catalogued is refused.",
            ),
        ] = None,
        cluster: Annotated[
            str | None,
            typer.Option(
                "--cluster",
                metavar="local[:N]|tcp://HOST:PORT",
                help="Run the per-trial pass as Dask tasks: N local worker processes (default 2), "
                "or on a running scheduler (its workers must see the same paths). Same output.",
            ),
        ] = None,
        where: Annotated[
            str | None,
            typer.Option(
                "--where",
                help="With --catalog: an SQL condition on its columns, e.g. "
                "\"surface = 'sphere' and speed_mps >= 0.075 and healthy\".",
            ),
        ] = None,
        window: Annotated[int, typer.Option(help="Window length in samples (100 = 1 s at 100 Hz).")] = 100,
        balance: Annotated[
            Balance,
            typer.Option(
                help="Class balance in each split: seeded random under-sampling, "
                "none, or under-sampling within each curvature x maneuver group."
            ),
        ] = Balance.UNDERSAMPLE,
        split: Annotated[
            str, typer.Option(help="Fractions train,val,test of the windows, grouped by trial.")
        ] = "0.8,0.1,0.1",
        holdout: Annotated[
            list[str] | None,
            typer.Option(
                help="KEY=VALUE[,VALUE]: matching trials only in test (keys: surface, "
                "curvature, maneuver, material, speed, force, direction, trial). Repeat "
                "for several keys (all must match)."
            ),
        ] = None,
        seed: Annotated[int, typer.Option(help="Seed of the split and the balancing.")] = 0,
        formats: Annotated[
            str,
            typer.Option(
                "--format",
                help="Comma-separated outputs: parquet, npy (alias npz: "
                "uncompressed .npy per split), mat (thesis data.mat tree).",
            ),
        ] = "parquet,npy",
        strict: Annotated[
            bool,
            typer.Option(
                help="Fail (exit 1) if any trial is partial, corrupt or incomplete, or has invalid "
                "(non-finite) samples, instead of skipping the trial or leaving the samples out."
            ),
        ] = False,
        slip_speed: SlipSpeed = 0.003,
        slip_omega: SlipOmega = 0.2,
        invalid_speed: InvalidSpeed = 0.3,
        contact_force: ContactForce = 0.5,
        npy_kpa: Annotated[
            bool,
            typer.Option(
                "--npy-kpa", help="Also write the zeroed kPa (samples_kpa.npy or pressure_kpa.npy)."
            ),
        ] = False,
        npy_layout: Annotated[
            NpyLayout,
            typer.Option(
                "--npy-layout",
                help="samples: each sample once with a window index (read with "
                "labeller.windowview.open_split); windows: every window materialised as "
                "pressure_counts.npy (N, W, 6), each sample stored up to W times.",
            ),
        ] = NpyLayout.SAMPLES,
        resample_hz: Annotated[
            float | None,
            typer.Option(
                "--resample-hz",
                metavar="RATE",
                help="Resample every trial onto a uniform RATE [Hz] grid before labelling (linear; "
                "nearest for counters and flags; never across a gap), so trials recorded at "
                "different frame rates can be exported together (they are refused otherwise).",
            ),
        ] = None,
        include_aborted: IncludeAborted = False,
        include_bad: Annotated[
            bool,
            typer.Option(
                "--include-bad",
                help="Also export the trials marked bad (`slipkit mark --bad`); by default they are "
                "left out and listed in the card.",
            ),
        ] = False,
    ) -> None:
        """Export trials as a balanced, leak-free dataset with a dataset card (README.md, card.json).

        Same trials, options and seed give byte-identical files.
        """
        config = ExportConfig(
            label=label_config(slip_speed, slip_omega, invalid_speed, contact_force),
            window=WindowConfig(length=window),
            balance=balance,
            split=parse_split(split),
            holdout=tuple(Holdout.parse(h) for h in holdout or ()),
            seed=seed,
            formats=parse_formats(formats),
            strict=strict,
            npy_kpa=npy_kpa,
            npy_layout=npy_layout,
            resample_hz=resample_hz,
            include_aborted=include_aborted,
            include_bad=include_bad,
        )
        status = Console(stderr=True, highlight=False)
        chosen = select_inputs(inputs or [], catalog, where)
        on = ClusterConfig.parse(cluster) if cluster is not None else None
        with RichProgress(status) as progress:
            result = export_to(chosen, output, config, progress, on)
        if result.set_aside:
            status.print(
                f"left out {len(result.set_aside)} trials in aborted/ or rejected/ folders "
                "(--include-aborted reads them)",
                markup=False,
                soft_wrap=True,
            )
        if result.marked_bad:
            names = ", ".join(name for name, _ in result.marked_bad)
            status.print(
                f"left out {len(result.marked_bad)} trials marked bad: {names} (--include-bad exports them)",
                markup=False,
                soft_wrap=True,
            )
        for name, reason in result.skipped:
            status.print(f"skipped {name}: {reason}", markup=False, soft_wrap=True)
        render(result, Console(highlight=False), output)
