"""Hive-partitioned Parquet: samples (one file per trial), windows index and trials, per split.

Layout under the dataset root::

    samples/split=<split>/<trial_id>.parquet   every sample with labels and annotations
    windows/split=<split>/<trial_id>.parquet   trial, end_row, label: one row per kept window
    trials/split=<split>/part-0.parquet        one row per trial: conditions, counts, sha256

A window spans samples rows end_row - W + 1 .. end_row of its trial (W in card.json). Read with
`polars.scan_parquet(root / "windows", hive_partitioning=True)`; the split is only in the path.
Fixed writer settings make the bytes reproducible.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from labeller.errors import DatasetWriteError

COMPRESSION_LEVEL = 3
ROW_GROUP_SIZE = 65_536


def write_table(frame: pl.DataFrame, path: Path) -> None:
    """Write one parquet file with the dataset's fixed settings."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        frame.write_parquet(
            path,
            compression="zstd",
            compression_level=COMPRESSION_LEVEL,
            statistics=True,
            row_group_size=ROW_GROUP_SIZE,
        )
    except pl.exceptions.ComputeError as exc:  # polars reports a failed write (a full disk) this way
        raise DatasetWriteError(f"{path}: cannot write: {exc}") from exc


def partition(root: Path, table: str, split: str) -> Path:
    """The directory of one table's split partition."""
    return root / table / f"split={split}"


def samples_path(root: Path, split: str, trial_id: str) -> Path:
    """Where a trial's samples go."""
    return partition(root, "samples", split) / f"{trial_id}.parquet"


def write_split_table(root: Path, table: str, split: str, frame: pl.DataFrame) -> Path:
    """Write a small per-split table (windows, trials) as part-0.parquet."""
    path = partition(root, table, split) / "part-0.parquet"
    write_table(frame, path)
    return path
