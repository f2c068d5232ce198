"""`slipkit info`: streams, rates, gaps, metadata and health of trial files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from schemas.summary import TrialSummary, summarize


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
    for name, values in summary.metadata.items():
        shown = {k: v for k, v in values.items() if name != "calibration" or k != "barometers"}
        if name == "calibration":
            shown["barometers"] = f"{len(values.get('barometers', []))} barometers"
        console.print(
            f"[bold]{name}[/bold]: " + ", ".join(f"{k}={json.dumps(v)}" for k, v in shown.items()),
            soft_wrap=True,
        )


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info(
        trials: Annotated[list[Path], typer.Argument(help="Trial files (.mcap or .mcap.partial).")],
        as_json: Annotated[
            bool, typer.Option("--json", help="Print one JSON object per trial (a list).")
        ] = False,
        no_crc: Annotated[bool, typer.Option("--no-crc", help="Skip the chunk CRC check.")] = False,
    ) -> None:
        """Per topic the type, message count, rate, duration and gaps; the metadata; the file's health."""
        summaries = [summarize(path, check_crc=not no_crc) for path in trials]
        if as_json:
            typer.echo(json.dumps([s.to_json() for s in summaries], indent=2))
            return
        console = Console(highlight=False, width=None if Console().is_terminal else 160)
        for summary in summaries:
            render(summary, console)
