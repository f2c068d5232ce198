"""A trial at a glance, right after it was recorded: how long, how much slip, how well the force
followed its target, and what the recording lost. The operator's console shows it to decide
whether to keep a trial; `slipkit label` gives the full picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from labeller.config import LabelConfig
from labeller.samples import label_loaded_trial
from labeller.sources import load_trial
from labeller.summary import summarize
from schemas.reader import TrialReader
from schemas.vocabulary import Phase

#: The phases in which the force regulator holds the fingertip on its target.
REGULATED_PHASES = (Phase.STATIC, Phase.SLIDE, Phase.ROTATE)


@dataclass(frozen=True, kw_only=True)
class TrialQuicklook:
    """The figures the console shows after a trial."""

    path: Path
    duration_s: float
    samples: int
    slip_fraction: float  # slip samples over labelled samples
    force_rms_error_n: float  # measured - target over the regulated phases (NaN: none recorded)
    gaps: int  # per-stream gap events plus losses, summed (the timing record)
    dropped: int  # per-stream drops (buffer overflows and samples never delivered), summed
    effective_rate_hz: float
    interval_error_p99_ms: float
    skew_p99_ms: float

    def line(self) -> str:
        """One line for a terminal."""
        force = "-" if math.isnan(self.force_rms_error_n) else f"{self.force_rms_error_n:.2f} N"
        return (
            f"{self.duration_s:.1f} s, {self.samples} samples, slip {self.slip_fraction:.0%}, "
            f"force RMS error {force}, gaps {self.gaps}, dropped {self.dropped}"
        )


def force_rms_error_n(maneuver: pl.DataFrame | None) -> float:
    """RMS of measured - target normal force over the regulated phases (NaN when there are none)."""
    if maneuver is None or maneuver.height == 0:
        return math.nan
    phases = maneuver.get_column("phase").to_numpy()
    regulated = np.isin(phases, [int(p) for p in REGULATED_PHASES])
    if not regulated.any():
        return math.nan
    error = (
        maneuver.get_column("measured_force_n").to_numpy()[regulated]
        - maneuver.get_column("target_force_n").to_numpy()[regulated]
    )
    return float(np.sqrt(np.mean(np.square(error))))


def quicklook(path: Path, label: LabelConfig | None = None) -> TrialQuicklook:
    """The figures of one finished trial (raises `UnusableTrialError` for one that cannot be read)."""
    loaded = load_trial(path)
    labelled = label_loaded_trial(loaded, label=label)
    counts = summarize(labelled.frame, len(labelled.window_ends))
    with TrialReader(path) as reader:
        timing = reader.timing
    stamps = loaded.samples.get_column("stamp_ns").to_numpy().astype(np.int64)
    duration_s = float(stamps.max() - stamps.min()) / 1e9
    return TrialQuicklook(
        path=path,
        duration_s=duration_s,
        samples=loaded.samples.height,
        slip_fraction=counts.slip_fraction,
        force_rms_error_n=force_rms_error_n(loaded.maneuver),
        gaps=sum(timing.gaps.values()) if timing else 0,
        dropped=sum(timing.dropped.values()) if timing else 0,  # overflows plus `missed` already
        effective_rate_hz=timing.effective_rate_hz if timing else math.nan,
        interval_error_p99_ms=timing.interval_error_p99_ns / 1e6 if timing else math.nan,
        skew_p99_ms=timing.skew_p99_ns / 1e6 if timing else math.nan,
    )
