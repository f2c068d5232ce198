"""Column access on samples frames: `<field>_<i>` groups as numpy arrays, required columns."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.errors import FrameError

F64 = npt.NDArray[np.float64]


def vector_columns(field: str, size: int = 6) -> list[str]:
    """The flattened column names of a fixed-size array field: `field_0` .. `field_{size-1}`."""
    return [f"{field}_{i}" for i in range(size)]


def require_columns(frame: pl.DataFrame, names: Iterable[str], what: str = "samples") -> None:
    """Raise FrameError naming every missing column."""
    missing = [n for n in names if n not in frame.columns]
    if missing:
        raise FrameError(
            f"the {what} frame lacks the column(s) {', '.join(missing)}; "
            "is it the /sync/sample frame of a slipkit trial?"
        )


def vector(frame: pl.DataFrame, field: str, size: int = 6) -> F64:
    """An (n, size) float64 array of a flattened array field; nulls become NaN."""
    names = vector_columns(field, size)
    require_columns(frame, names)
    if frame.height == 0:
        return np.zeros((0, size), dtype=np.float64)
    out = frame.select(pl.col(n).cast(pl.Float64) for n in names).to_numpy()
    return np.ascontiguousarray(out, dtype=np.float64)


def column(frame: pl.DataFrame, name: str, dtype: type[np.generic]) -> npt.NDArray[np.generic]:
    """One column as a numpy array of `dtype`."""
    require_columns(frame, [name])
    return frame.get_column(name).to_numpy().astype(dtype, copy=False)
