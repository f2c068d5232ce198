"""Label summaries of a labelled trial: counts, per stroke, per contiguous slip segment (pure)."""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from labeller.label import SLIP_TYPES, STATUSES


@dataclass(frozen=True, kw_only=True)
class LabelSummary:
    """Counts of one trial's samples."""

    samples: int
    labelled: int
    slip: int
    windows: int
    excluded: dict[str, int]  # per status other than "ok"
    slip_types: dict[str, int]  # labelled samples per slip type

    @property
    def slip_fraction(self) -> float:
        """Slip samples over labelled samples (0 when nothing is labelled)."""
        return self.slip / self.labelled if self.labelled else 0.0


def summarize(frame: pl.DataFrame, windows: int) -> LabelSummary:
    """The counts of a labelled samples frame (see samples.SAMPLE_COLUMNS)."""
    status = frame.get_column("status").value_counts()
    by_status = dict(zip(status["status"].cast(pl.String), status["count"], strict=True))
    kinds = frame.get_column("slip_type").drop_nulls().value_counts()
    by_kind = dict(zip(kinds["slip_type"].cast(pl.String), kinds["count"], strict=True))
    return LabelSummary(
        samples=frame.height,
        labelled=int(by_status.get("ok", 0)),
        slip=int(frame.get_column("slip").sum()),
        windows=windows,
        excluded={s: int(by_status.get(s, 0)) for s in STATUSES[1:]},
        slip_types={k: int(by_kind.get(k, 0)) for k in SLIP_TYPES},
    )


def has_strokes(frame: pl.DataFrame) -> bool:
    """Whether the trial recorded maneuver strokes."""
    return bool((frame.get_column("stroke_index").fill_null(-1) >= 0).any())


def stroke_table(frame: pl.DataFrame) -> pl.DataFrame:
    """Per stroke (stroke_index >= 0): samples, labelled, slip, slip fraction, peak speeds."""
    return (
        frame.filter(pl.col("stroke_index") >= 0)
        .group_by("stroke_index")
        .agg(
            pl.len().alias("samples"),
            pl.col("labelled").sum().alias("labelled"),
            pl.col("slip").sum().alias("slip"),
            pl.col("tangential_speed_mps").filter(pl.col("labelled")).max().alias("peak_speed_mps"),
            pl.col("sensor_wz_radps").filter(pl.col("labelled")).abs().max().alias("peak_omega_radps"),
        )
        .with_columns((pl.col("slip") / pl.col("labelled")).fill_nan(0.0).alias("slip_fraction"))
        .sort("stroke_index")
    )


def slip_segments(frame: pl.DataFrame) -> pl.DataFrame:
    """Contiguous runs of slip samples (one gap segment, no unlabelled sample inside)."""
    slipping = pl.col("slip").fill_null(False)
    run_start = slipping & ~(
        slipping.shift(1, fill_value=False) & (pl.col("segment") == pl.col("segment").shift(1))
    )
    return (
        frame.with_columns(run_start.cum_sum().alias("_run"), slipping.alias("_slipping"))
        .filter(pl.col("_slipping"))
        .group_by("_run")
        .agg(
            pl.col("row").first().alias("start_row"),
            pl.col("row").last().alias("end_row"),
            pl.col("stamp_ns").first().alias("_start_ns"),
            pl.col("stamp_ns").last().alias("_end_ns"),
            pl.col("slip_type").mode().sort().first().alias("slip_type"),
            pl.col("tangential_speed_mps").max().alias("peak_speed_mps"),
            pl.col("sensor_wz_radps").abs().max().alias("peak_omega_radps"),
        )
        .sort("start_row")
        .with_columns(
            ((pl.col("_start_ns") - frame.get_column("stamp_ns").min()) / 1e9).alias("start_s"),
            ((pl.col("_end_ns") - pl.col("_start_ns")) / 1e9).alias("duration_s"),
        )
        .select(
            "start_row", "end_row", "start_s", "duration_s", "slip_type", "peak_speed_mps", "peak_omega_radps"
        )
    )
