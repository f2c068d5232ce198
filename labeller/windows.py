"""Windows of consecutive samples labelled by their last sample, never crossing a gap (pure).

A trial is cut into segments wherever the stamp difference exceeds gap_factor x the nominal frame
period, stamps go backwards, or `takktile_seq` does not advance by exactly one. A window ending at
row e spans rows e - length + 1 .. e of one segment and is valid only if row e is labelled.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.config import WindowConfig
from labeller.frames import require_columns

I64 = npt.NDArray[np.int64]


def segment_starts(
    stamp_ns: I64, takktile_seq: I64 | None, period_ns: float, gap_factor: float
) -> npt.NDArray[np.bool_]:
    """True at each row that starts a segment (row 0 and the row after every gap)."""
    n = stamp_ns.shape[0]
    starts = np.zeros(n, dtype=np.bool_)
    if n == 0:
        return starts
    starts[0] = True
    dt = np.diff(stamp_ns)
    breaks = (dt > gap_factor * period_ns) | (dt <= 0)
    if takktile_seq is not None:
        breaks |= np.diff(takktile_seq) != 1
    starts[1:] = breaks
    return starts


def segment_ids(starts: npt.NDArray[np.bool_]) -> npt.NDArray[np.int32]:
    """0-based segment number of every row."""
    return (np.cumsum(starts, dtype=np.int64) - 1).astype(np.int32)


def rows_since_start(starts: npt.NDArray[np.bool_]) -> I64:
    """How many rows precede each row within its segment."""
    index = np.arange(starts.shape[0], dtype=np.int64)
    start_index = np.maximum.accumulate(np.where(starts, index, 0))
    out: I64 = index - start_index
    return out


def window_ends(labelled: npt.NDArray[np.bool_], starts: npt.NDArray[np.bool_], length: int) -> I64:
    """Rows where a valid window of `length` samples ends, ascending."""
    full = rows_since_start(starts) >= length - 1
    ends: I64 = np.flatnonzero(full & labelled).astype(np.int64)
    return ends


def trial_window_ends(frame: pl.DataFrame, *, period_ns: float, config: WindowConfig) -> I64:
    """Valid window ends of a labelled trial frame (columns stamp_ns, labelled, takktile_seq)."""
    require_columns(frame, ["stamp_ns", "labelled"])
    stamps = frame.get_column("stamp_ns").to_numpy().astype(np.int64)
    seq = (
        frame.get_column("takktile_seq").to_numpy().astype(np.int64)
        if "takktile_seq" in frame.columns
        else None
    )
    starts = segment_starts(stamps, seq, period_ns, config.gap_factor)
    labelled = frame.get_column("labelled").to_numpy().astype(np.bool_)
    return window_ends(labelled, starts, config.length)


def gather(
    values: npt.NDArray[np.floating],
    ends: I64,
    length: int,
    out: npt.NDArray[np.floating] | None = None,
) -> npt.NDArray[np.floating]:
    """The (len(ends), length, ...) windows of `values` (rows) ending at `ends` (into `out`)."""
    offsets = np.arange(-length + 1, 1, dtype=np.int64)
    index = ends[:, None] + offsets[None, :]
    if out is None:
        result: npt.NDArray[np.floating] = values[index]
        return result
    np.take(values, index, axis=0, out=out)
    return out
