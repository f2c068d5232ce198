"""Resampling a /sync/sample frame onto a uniform grid of stamps (pure), for `--resample-hz`.

The grid is `t0 + k / rate` from the trial's first stamp. Continuous (float) columns are
interpolated linearly between the two samples around a grid stamp, the TCP orientation by slerp
(rotation vectors do not interpolate component-wise near pi; schemas.rotations); every other column
(counters, ids, flags, text) takes the nearer sample's value. Nothing is made up across a segment
break: a grid stamp between two samples a gap (or a frame-counter jump) apart is left out, and the
first grid stamp after a break starts a new segment of the result. A non-finite value on either
side of a grid stamp makes the interpolated value non-finite, so invalid samples stay invalid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.errors import FrameError
from labeller.frames import vector_columns
from schemas.rotations import interpolate_pose_rows

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
_POSE = vector_columns("tcp_pose")
#: At most this many grid samples per source sample (a 1 Hz trial at 1 kHz would be 1000 x).
MAX_UPSAMPLING = 20


@dataclass(frozen=True)
class Resampled:
    """A resampled frame and the rows that start its segments."""

    frame: pl.DataFrame
    starts: npt.NDArray[np.bool_]


@dataclass(frozen=True)
class _Grid:
    stamps: I64  # grid stamps
    lo: I64  # source row at or before each grid stamp
    hi: I64  # source row after it (== lo on an exact hit)
    u: F64  # fraction of the way from lo to hi
    starts: npt.NDArray[np.bool_]


def _ranges(stamps: I64, starts: npt.NDArray[np.bool_], period: float) -> list[tuple[int, int, int, int]]:
    """(first row, last row, first k, last k) of each segment that holds grid stamps t0 + k period."""
    t0 = int(stamps[0])
    begin = np.flatnonzero(starts)
    end = np.append(begin[1:], stamps.shape[0]) - 1
    out = []
    for a, b in zip(begin.tolist(), end.tolist(), strict=True):
        # Within a segment the stamps increase (a step <= 0 is a break): grid stamps in [s_a, s_b].
        k0 = int(np.ceil((int(stamps[a]) - t0) / period - 1e-9))
        k1 = int(np.floor((int(stamps[b]) - t0) / period + 1e-9))
        if k1 >= k0:
            out.append((a, b, k0, k1))
    return out


def _grid(stamps: I64, starts: npt.NDArray[np.bool_], rate_hz: float) -> _Grid:
    period = 1e9 / rate_hz
    ranges = _ranges(stamps, starts, period)
    total = sum(k1 - k0 + 1 for _, _, k0, k1 in ranges)
    if total > MAX_UPSAMPLING * stamps.shape[0]:
        raise FrameError(
            f"resampling {stamps.shape[0]} samples at {rate_hz:g} Hz would make {total} (more than "
            f"{MAX_UPSAMPLING} x as many); choose a rate closer to the trial's own."
        )
    parts: list[tuple[I64, I64, npt.NDArray[np.bool_]]] = []
    for a, b, k0, k1 in ranges:
        t = int(stamps[0]) + np.round(np.arange(k0, k1 + 1, dtype=np.float64) * period).astype(np.int64)
        t = t[(t >= stamps[a]) & (t <= stamps[b])]
        if t.shape[0] == 0:
            continue
        lo = np.clip(np.searchsorted(stamps[a : b + 1], t, side="right") - 1 + a, a, b).astype(np.int64)
        first = np.zeros(t.shape[0], dtype=np.bool_)
        first[0] = True
        parts.append((t, lo, first))
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return _Grid(empty, empty, empty, np.zeros(0), np.zeros(0, dtype=np.bool_))
    t = np.concatenate([p[0] for p in parts])
    lo = np.concatenate([p[1] for p in parts])
    exact = stamps[lo] == t
    hi = np.where(exact, lo, np.minimum(lo + 1, stamps.shape[0] - 1))
    span = (stamps[hi] - stamps[lo]).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(span > 0, (t - stamps[lo]) / span, 0.0)
    return _Grid(t, lo, hi, np.clip(u, 0.0, 1.0), np.concatenate([p[2] for p in parts]))


def _mix(a: F64, b: F64, u: F64) -> F64:
    out: F64 = np.where(u <= 0.0, a, np.where(u >= 1.0, b, a + (b - a) * u))
    return out


def resample(samples: pl.DataFrame, starts: npt.NDArray[np.bool_], rate_hz: float) -> Resampled:
    """`samples` on a grid at `rate_hz`, never interpolating across a row where `starts` is True."""
    if samples.height == 0:
        return Resampled(samples, np.zeros(0, dtype=np.bool_))
    stamps = samples.get_column("stamp_ns").to_numpy().astype(np.int64)
    grid = _grid(stamps, starts, rate_hz)
    nearest = np.where(grid.u <= 0.5, grid.lo, grid.hi)
    out = samples[nearest]  # every column its nearer sample's value (nulls stay null)
    replaced: list[pl.Series] = [pl.Series("stamp_ns", grid.stamps).cast(samples.schema["stamp_ns"])]
    floats = [
        c
        for c, dtype in samples.schema.items()
        if dtype.is_float() and c not in _POSE and samples.get_column(c).null_count() == 0
    ]
    for name in floats:
        values = samples.get_column(name).to_numpy().astype(np.float64)
        mixed = _mix(values[grid.lo], values[grid.hi], grid.u)
        replaced.append(pl.Series(name, mixed).cast(samples.schema[name]))
    if all(c in samples.columns and samples.get_column(c).null_count() == 0 for c in _POSE):
        pose = samples.select(pl.col(c).cast(pl.Float64) for c in _POSE).to_numpy()
        with np.errstate(invalid="ignore"):
            mixed_pose = interpolate_pose_rows(pose[grid.lo], pose[grid.hi], grid.u)
        mixed_pose = np.where((grid.u >= 1.0)[:, None], pose[grid.hi], mixed_pose)
        replaced += [pl.Series(c, mixed_pose[:, i]).cast(samples.schema[c]) for i, c in enumerate(_POSE)]
    return Resampled(out.with_columns(replaced), grid.starts)
