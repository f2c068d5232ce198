"""`slipkit label`: each trial's slip labels summarised (counts, per stroke or per slip segment)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from labeller.config import LabelConfig, WindowConfig
from labeller.contact import ContactBasis
from labeller.errors import FrameError, UnusableTrialError
from labeller.rates import rate_text
from labeller.samples import LabelledTrial, label_loaded_trial
from labeller.sources import SET_ASIDE_DIRS, find_trials, load_trial
from labeller.summary import has_strokes, slip_segments, stroke_table, summarize
from labeller.validity import INVALID_FIELDS
from slipkit.commands.label_options import (
    ContactForce,
    IncludeAborted,
    InvalidSpeed,
    SlipOmega,
    SlipSpeed,
    label_config,
)
from slipkit.errors import CliError


def _counts_table(labelled: LabelledTrial) -> Table:
    s = summarize(labelled.frame, len(labelled.window_ends))
    table = Table(show_edge=False, show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row("frame rate", rate_text(labelled.frame_rate_hz))
    table.add_row("samples", str(s.samples))
    table.add_row("labelled", str(s.labelled))
    for status, count in s.excluded.items():
        table.add_row(f"excluded: {status.replace('_', ' ')}", str(count))
    if s.excluded.get("non_finite"):  # which values made samples invalid (a sample may have several)
        for name in INVALID_FIELDS:
            if labelled.invalid.get(name):
                table.add_row(f"  non-finite {name}", str(labelled.invalid[name]))
    table.add_row("slip", f"{s.slip} ({s.slip_fraction:.1%} of labelled)")
    for kind, count in s.slip_types.items():
        table.add_row(f"  type {kind}", str(count))
    table.add_row("valid windows", str(s.windows))
    check = labelled.contact
    table.add_row("contact rule", check.rule.replace("_", " "))
    if check.before_zero:
        table.add_row("  before the force zeroing", str(check.before_zero))
    table.add_row("  force, barometers at noise", str(check.force_only))
    table.add_row("  barometers, force below threshold", str(check.barometers_only))
    return table


def _contact_lines(labelled: LabelledTrial, config: LabelConfig) -> list[str]:
    """The trial's contact rule in words and, when flagged, why."""
    check = labelled.contact
    basis = ContactBasis(check.rule, tare_noise_counts=check.tare_noise_counts)
    lines = [f"contact: {basis.describe(config)}"]
    if not check.cross_checked:
        lines.append("contact: no zeroed barometer counts in this trial: the force alone decides")
    if check.flagged:
        lines.append(
            f"[yellow]flagged[/]: {check.describe()} (longer than {config.contact_disagreement_s:g} s)"
        )
    return lines


def _detail_table(labelled: LabelledTrial, limit: int) -> tuple[str, Table]:
    frame = labelled.frame
    if has_strokes(frame):
        rows = stroke_table(frame)
        title = f"per stroke ({rows.height})"
        columns = [
            "stroke_index",
            "samples",
            "labelled",
            "slip",
            "slip_fraction",
            "peak_speed_mps",
            "peak_omega_radps",
        ]
    else:
        rows = slip_segments(frame)
        title = f"slip segments ({rows.height}{f', first {limit}' if rows.height > limit else ''})"
        columns = [
            "start_row",
            "end_row",
            "start_s",
            "duration_s",
            "slip_type",
            "peak_speed_mps",
            "peak_omega_radps",
        ]
    table = Table(show_edge=False, header_style="bold")
    for column in columns:
        table.add_column(column.replace("_", " "), justify="right")
    for row in rows.head(limit).iter_rows(named=True):
        table.add_row(*(_fmt(row[c]) for c in columns))
    return title, table


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "-" if value is None else str(value)


def register(app: typer.Typer) -> None:
    @app.command("label")
    def label(
        trials: Annotated[
            list[str],
            typer.Argument(
                help="Trial files (.mcap) or directories searched recursively (but for their "
                "aborted/ and rejected/ folders; see --include-aborted), as paths or fsspec URLs."
            ),
        ],
        *,
        slip_speed: SlipSpeed = 0.003,
        slip_omega: SlipOmega = 0.2,
        invalid_speed: InvalidSpeed = 0.3,
        contact_force: ContactForce = 0.5,
        window: Annotated[int, typer.Option(help="Window length in samples, for the window count.")] = 100,
        limit: Annotated[int, typer.Option(help="Show at most this many strokes or slip segments.")] = 20,
        include_aborted: IncludeAborted = False,
    ) -> None:
        """Print each trial's label summary: counts, slip fraction, per stroke (when the trial has
        /maneuver/state) or else per contiguous slip segment."""
        if limit < 0:
            raise CliError(f"--limit must be >= 0 rows, got {limit}.", exit_code=2)
        config = label_config(slip_speed, slip_omega, invalid_speed, contact_force)
        console = Console(highlight=False, width=None if Console().is_terminal else 160)
        status = Console(stderr=True, highlight=False)
        window_config = WindowConfig(length=window)
        found = find_trials(trials, include_set_aside=include_aborted)
        if found.set_aside:
            status.print(
                f"left out {len(found.set_aside)} trials in "
                f"{' or '.join(f'{d}/' for d in SET_ASIDE_DIRS)} folders (--include-aborted reads them)",
                markup=False,
            )
        if not found.paths:
            raise CliError(f"no trial files (*.mcap) found in {', '.join(str(p) for p in trials)}.")
        failed: list[str] = []
        flagged: list[str] = []
        for path in found.paths:
            try:
                loaded = load_trial(path)
                labelled = label_loaded_trial(loaded, label=config, window=window_config)
            except (UnusableTrialError, FrameError) as exc:
                reason = str(exc) if isinstance(exc, UnusableTrialError) else f"{path.name}: {exc}"
                status.print(f"skipped: {reason}", markup=False, soft_wrap=True)
                failed.append(path.name)
                continue
            c = labelled.conditions
            console.print(
                f"[bold]{path}[/bold]  trial {c.trial_id}: {c.maneuver} on {c.curvature}, {c.speed_bin}",
                soft_wrap=True,
            )
            console.print(_counts_table(labelled))
            for line in _contact_lines(labelled, config):
                console.print(line, soft_wrap=True)
            if labelled.contact.flagged:
                flagged.append(path.name)
            title, table = _detail_table(labelled, limit)
            console.print(title)
            console.print(table)
        if flagged:
            console.print(
                f"[yellow]{len(flagged)} of {len(found.paths)} trials flagged[/]: force and barometers "
                f"disagree for longer than {config.contact_disagreement_s:g} s: {escape(', '.join(flagged))}",
                soft_wrap=True,
            )
        if failed:
            raise CliError(
                f"{len(failed)} of {len(found.paths)} trials could not be labelled: {', '.join(failed)}",
                exit_code=1,
            )
