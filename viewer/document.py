"""The trial's metadata records as one Markdown document for Rerun's text view."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from typing import Any

from schemas.metadata import Calibration, MetadataRecord, TrialInfo
from viewer.surfaces import SurfaceGeometry, describe


def _cell(value: Any) -> str:
    if value is None or value in ("", {}):
        return "–"
    text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return text.replace("|", "\\|").replace("\n", " ")


def _table(record: MetadataRecord) -> list[str]:
    lines = ["| field | value |", "|---|---|"]
    for f in dataclasses.fields(record):
        if isinstance(record, Calibration) and f.name == "barometers":
            continue
        lines.append(f"| {f.name} | {_cell(getattr(record, f.name))} |")
    return lines


def _calibration(calibration: Calibration) -> list[str]:
    lines = [
        "| row | column | a0 | b1 | b2 | c12 | zero kPa | zero adc |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for b in calibration.barometers:
        lines.append(
            f"| {b.row} | {b.column} | {b.a0:.4g} | {b.b1:.4g} | {b.b2:.4g} | {b.c12:.4g} "
            f"| {b.zero_kpa:.3f} | {b.zero_adc} |"
        )
    return lines


def trial_markdown(
    trial: TrialInfo,
    records: Iterable[MetadataRecord | None] = (),
    *,
    surface: SurfaceGeometry | None = None,
    notes: Iterable[str] = (),
) -> str:
    """Markdown of the trial record, the other records present, and how the view was derived."""
    lines = [f"# Trial {trial.trial_id}", "", f"{trial.maneuver} on {trial.curvature_label}", ""]
    lines += ["## trial", "", *_table(trial), ""]
    for record in records:
        if record is None:
            continue
        lines += [f"## {record.record_name}", "", *_table(record), ""]
        if isinstance(record, Calibration) and record.barometers:
            lines += [*_calibration(record), ""]
    view = [f"- {note}" for note in notes]
    if surface is not None:
        x, y, z = surface.top_m
        view.insert(
            0, f"- {describe(surface)} surface, top ({x:.3f}, {y:.3f}, {z:.3f}) m, from {surface.source}"
        )
    if view:
        lines += ["## view", "", *view]
    return "\n".join(lines).rstrip() + "\n"
