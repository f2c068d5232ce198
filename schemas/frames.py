"""A trial as polars DataFrames, one per stream (vectorised where the layout allows)."""

from __future__ import annotations

from pathlib import Path

import polars as pl

from schemas.reader import TrialReader


def trial_frames(path: Path | str, topics: list[str] | None = None) -> dict[str, pl.DataFrame]:
    """Every stream (or the given topics) of a trial as a DataFrame keyed by topic."""
    with TrialReader(path) as reader:
        wanted = topics if topics is not None else sorted(reader.channels)
        return {topic: reader.frame(topic) for topic in wanted}
