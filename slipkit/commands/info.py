"""`slipkit info`: streams, rates, gaps, metadata and health of trial files."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from schemas.errors import TrialFormatError

if TYPE_CHECKING:
    from schemas.summary import TrialSummary


def _fmt_rate(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def render(summary: TrialSummary, console: Console) -> None:
    """A trial summary as rich tables."""
    console.print(
        f"[bold]{summary.path}[/bold]  {summary.size_bytes / 1e6:.2f} MB  "
        f"health: {summary.health}  crc: {summary.crc}" + ("  (torn tail)" if summary.torn_tail else "")
    )
    table = Table(show_edge=False, header_style="bold")
    for column in (
        "topic",
        "type",
        "messages",
        "duration s",
        "Hz median",
        "min",
        "max",
        "gaps",
        "longest gap s",
    ):
        table.add_column(column, justify="left" if column in ("topic", "type") else "right")
    for t in summary.topics:
        table.add_row(
            t.topic,
            t.typename.replace("/msg/", "/"),
            str(t.messages),
            f"{t.duration_s:.2f}",
            _fmt_rate(t.rate_median_hz),
            _fmt_rate(t.rate_min_hz),
            _fmt_rate(t.rate_max_hz),
            str(t.gaps),
            f"{t.longest_gap_s:.3f}" if t.gaps else "-",
        )
    console.print(table)
    for t in summary.topics:
        if t.schema == "own":
            console.print(
                f"note: {t.topic} was written with another definition of {t.typename}; "
                "it is read by the file's own definition, fields matched by name",
                markup=False,
            )
        elif t.schema != "current":
            console.print(f"note: {t.topic} cannot be decoded: {t.schema}", markup=False)
    for name, values in summary.metadata.items():
        if name == "review" and isinstance(values.get("verdict"), str):
            console.print(f"[bold]review[/bold]: {escape(_review_line(values))}", soft_wrap=True)
            continue
        shown = dict(values)
        barometers = values.get("barometers")
        if name == "calibration" and isinstance(barometers, list):
            shown["barometers"] = _barometers_in_brief(barometers)
        console.print(
            f"[bold]{name}[/bold]: "
            + ", ".join(f"{k}={json.dumps(v, default=repr)[:200]}" for k, v in shown.items()),
            soft_wrap=True,
        )
    for line in summary.damaged_chunks:
        console.print(f"damaged: {line}", markup=False, soft_wrap=True)


def _review_line(review: dict[str, Any]) -> str:
    """`bad: slid off the edge (marked by ana at 2025-05-02T10:11:12+00:00)`."""
    note = review.get("note")
    by, at = review.get("marked_by") or "someone", review.get("marked_at") or "an unknown time"
    return f"{review['verdict']}" + (f": {note}" if note else "") + f" (marked by {by} at {at})"


def _barometers_in_brief(barometers: list[object]) -> str:
    """How many, and which got another sensor's coefficients from the firmware (docs/hardware.md §1)."""
    swapped = [
        f"({b['row']}, {b['column']}) has ({b['coefficients_of'][0]}, {b['coefficients_of'][1]})'s"
        for b in barometers
        if isinstance(b, dict)
        and isinstance(b.get("coefficients_of"), list)
        and len(b["coefficients_of"]) == 2
    ]
    brief = f"{len(barometers)} barometers"
    return f"{brief}; coefficients: {', '.join(swapped)}" if swapped else brief


def problems(summaries: list[TrialSummary]) -> str:
    """One line naming every file with damaged chunks or invalid metadata; "" when there is none."""
    lines = [f"{s.path}: {'; '.join(s.problems)}" for s in summaries if s.problems]
    return " | ".join(lines)


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info(
        trials: Annotated[
            list[str], typer.Argument(help="Trial files (.mcap or .mcap.partial), as paths or fsspec URLs.")
        ],
        as_json: Annotated[
            bool, typer.Option("--json", help="Print one JSON object per trial (a list).")
        ] = False,
        no_crc: Annotated[bool, typer.Option("--no-crc", help="Skip the chunk CRC check.")] = False,
    ) -> None:
        """Per topic the type, message count, rate, duration and gaps; the metadata; the file's health.

        Exit status 1 when a chunk fails its CRC or a metadata record is invalid (after the report).
        """
        from schemas.summary import summarize  # the reader (polars): not at start-up
        from slipkit.trialfiles import local_files

        summaries = [summarize(path, check_crc=not no_crc) for path in local_files(trials)]
        warn = Console(stderr=True, highlight=False, soft_wrap=True)
        for summary in summaries:
            for line in summary.metadata_warnings:
                warn.print(f"warning: {summary.path}: {line}", markup=False)
        if as_json:
            typer.echo(json.dumps([s.to_json() for s in summaries], indent=2, default=repr))
        else:
            console = Console(highlight=False, width=None if Console().is_terminal else 160)
            for summary in summaries:
                render(summary, console)
        found = problems(summaries)
        if found:
            raise TrialFormatError(found)
