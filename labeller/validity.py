"""Which samples are invalid: a non-finite pressure (on a live channel), pose, speed or force (pure).

An invalid sample is never labelled, and no window contains one: the trial is cut there as at a
gap. Dead barometers record NaN by design (recorder.channels), so only the channels the rig's
unit has a live barometer on are checked; a pressure field a trial did not record at all (every
value null, or a kPa field NaN throughout, as a bag imported without calibration has) is not
checked either. The zeroed counts, which every export format's windows hold, always are.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.frames import vector, vector_columns
from schemas.metadata import RigInfo

Mask = npt.NDArray[np.bool_]

#: The fields whose non-finite values make a sample invalid, in the order they are reported.
INVALID_FIELDS = ("pressure", "pose", "speed", "force")
PRESSURE_FIELDS = ("pressure_zeroed_counts", "pressure_zeroed_kpa", "pressure_kpa")
EXPORTED_PRESSURE = "pressure_zeroed_counts"  # what every format's windows hold: always checked
CHANNELS = 6


def live_channels(rig: RigInfo) -> tuple[int, ...]:
    """The /sync/sample channels with a live barometer (all six when the rig marks none alive)."""
    mask = rig.alive_map[rig.unit]
    live = tuple(c for c in range(CHANNELS) if mask >> c & 1)
    return live or tuple(range(CHANNELS))  # no alive map recorded: every channel must be finite


def pressure_invalid(samples: pl.DataFrame, channels: Sequence[int]) -> Mask:
    """True where a recorded pressure field is non-finite or missing on one of `channels`."""
    bad = np.zeros(samples.height, dtype=np.bool_)
    for name in PRESSURE_FIELDS:
        columns = [f"{name}_{c}" for c in channels]
        if not columns or any(c not in samples.columns for c in columns):
            continue
        if all(samples.get_column(c).null_count() == samples.height for c in columns):
            continue  # the field is not in this trial (an older or foreign file)
        values = samples.select(pl.col(c).cast(pl.Float64) for c in columns).to_numpy()
        finite = np.isfinite(values)  # a null (missing value) becomes NaN here
        if name != EXPORTED_PRESSURE and not finite.any():
            continue  # kPa never computed (a bag imported without calibration): not recorded
        bad |= ~finite.all(axis=1)
    return bad


def non_finite(samples: pl.DataFrame, pressure_channels: Sequence[int] | None) -> dict[str, Mask]:
    """Per field of INVALID_FIELDS, True where a sample holds a non-finite or missing value.

    `pressure_channels=None` leaves the pressures unchecked.
    """
    n = samples.height
    out = {"pressure": np.zeros(n, dtype=np.bool_)}
    if pressure_channels is not None:
        out["pressure"] = pressure_invalid(samples, pressure_channels)
    for name in ("pose", "speed", "force"):
        field = f"tcp_{name}"
        if vector_columns(field)[0] in samples.columns:
            out[name] = np.asarray(~np.isfinite(vector(samples, field)).all(axis=1), dtype=np.bool_)
        else:
            out[name] = np.zeros(n, dtype=np.bool_)
    return out


def any_invalid(masks: Mapping[str, Mask]) -> Mask:
    """True where any field is invalid."""
    fields = list(masks.values())
    out = np.zeros(fields[0].shape[0] if fields else 0, dtype=np.bool_)
    for mask in fields:
        out |= mask
    return out


def counts(masks: Mapping[str, Mask]) -> dict[str, int]:
    """Invalid samples per field, and their union under "total"."""
    out = {name: int(masks[name].sum()) for name in INVALID_FIELDS if name in masks}
    out["total"] = int(any_invalid(masks).sum())
    return out


def describe(invalid: Mapping[str, int]) -> str:
    """`non-finite pressure (250), speed (3)`: the fields that made samples invalid."""
    parts = [f"{name} ({invalid[name]})" for name in INVALID_FIELDS if invalid.get(name, 0)]
    return "non-finite " + ", ".join(parts) if parts else "none"


def cut_at_invalid(starts: Mask, invalid: Mask) -> Mask:
    """Segment starts with every invalid row and the row after it starting a new segment."""
    out = starts | invalid
    out[1:] |= invalid[:-1]
    return out
