"""A trial's samples table: labels, annotations, gap segments and valid window ends (pure)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.annotate import (
    CONDITION_COLUMNS,
    DIRECTION_COLUMNS,
    MANEUVER_COLUMNS,
    TrialConditions,
    annotate,
    attach_maneuver,
)
from labeller.config import LabelConfig, WindowConfig
from labeller.contact import ContactBasis, ContactCheck, check_contact
from labeller.frames import vector_columns
from labeller.label import LABEL_COLUMNS, STATUSES, label_with_contact
from labeller.rates import frame_rate_hz
from labeller.resample import resample
from labeller.sources import LoadedTrial
from labeller.validity import INVALID_FIELDS, counts, cut_at_invalid, live_channels, non_finite
from labeller.windows import segment_ids, segment_starts, window_ends
from schemas.metadata import ContactInfo, RigInfo, TrialInfo

_VECTORS = (
    "pressure_zeroed_counts",
    "pressure_zeroed_kpa",
    "pressure_kpa",
    "temperature_c",
    "tcp_pose",
    "tcp_speed",
    "tcp_force",
)
#: The columns of an exported samples table, in order (optional source columns become null).
SAMPLE_COLUMNS: tuple[str, ...] = (
    "trial",
    "row",
    "segment",
    "stamp_ns",
    "seq",
    "takktile_seq",
    "robot_valid",
    *(c for v in _VECTORS for c in vector_columns(v)),
    *(c for c in LABEL_COLUMNS if c != "row"),  # the row leads, beside the trial
    *DIRECTION_COLUMNS,
    *MANEUVER_COLUMNS,
    *CONDITION_COLUMNS,
)
_OPTIONAL = {"seq": pl.UInt64, "takktile_seq": pl.UInt64} | {
    c: pl.Float64 for v in _VECTORS[:4] for c in vector_columns(v)
}


@dataclass(frozen=True)
class LabelledTrial:
    """One trial, labelled and annotated, with the rows where valid windows end."""

    conditions: TrialConditions
    frame: pl.DataFrame  # SAMPLE_COLUMNS
    window_ends: npt.NDArray[np.int64]  # ascending rows
    frame_rate_hz: float = 0.0  # of the source samples (median stamp step; see labeller.rates)
    invalid: dict[str, int] = field(default_factory=dict)  # invalid samples per field, and "total"
    contact: ContactCheck = field(default_factory=lambda: ContactCheck(rule="unrecorded"))

    @property
    def longest_segment(self) -> int:
        """Rows in the longest stretch without a gap or an invalid sample (0: none)."""
        status = self.frame.get_column("status").to_physical().to_numpy()
        segment = self.frame.get_column("segment").to_numpy()[status != STATUSES.index("non_finite")]
        return int(np.bincount(segment).max()) if segment.shape[0] else 0

    @property
    def window_labels(self) -> npt.NDArray[np.int8]:
        """1 for slip, 0 for no slip, per window end."""
        slip = self.frame.get_column("slip").gather(self.window_ends).cast(pl.Int8)
        out: npt.NDArray[np.int8] = slip.to_numpy().astype(np.int8)
        return out


def label_loaded_trial(
    loaded: LoadedTrial,
    *,
    label: LabelConfig | None = None,
    window: WindowConfig | None = None,
    resample_hz: float | None = None,
) -> LabelledTrial:
    """`label_trial` on a loaded trial, with its own contact record and tare noise."""
    return label_trial(
        loaded.samples,
        trial=loaded.trial,
        rig=loaded.rig,
        maneuver=loaded.maneuver,
        label=label,
        window=window,
        resample_hz=resample_hz,
        contact=loaded.contact,
        tare_noise_counts=loaded.tare_noise_counts,
    )


def label_trial(
    samples: pl.DataFrame,
    *,
    trial: TrialInfo,
    rig: RigInfo,
    maneuver: pl.DataFrame | None = None,
    label: LabelConfig | None = None,
    window: WindowConfig | None = None,
    resample_hz: float | None = None,
    contact: ContactInfo | None = None,
    tare_noise_counts: float | None = None,
) -> LabelledTrial:
    """Label, annotate and window one trial's /sync/sample frame (resampled first if asked).

    `contact` is the trial's `contact` record (None: it has none; see labeller.contact);
    `tare_noise_counts` the unit's Padc noise at the tare (`LoadedTrial.tare_noise_counts`)."""
    label = label or LabelConfig()
    window = window or WindowConfig()
    missing = [pl.lit(None, dtype=t).alias(c) for c, t in _OPTIONAL.items() if c not in samples.columns]
    samples = samples.with_columns(missing)
    stamps = samples.get_column("stamp_ns").to_numpy().astype(np.int64)
    rate = frame_rate_hz(stamps, rig.frame_rate_hz, str(trial.trial_id))
    seq_col = samples.get_column("takktile_seq")
    seq = None if seq_col.null_count() else seq_col.to_numpy().astype(np.int64)
    starts = segment_starts(stamps, seq, 1e9 / rate, window.gap_factor)
    if resample_hz is not None:
        # The breaks of the source carry over; counters are no longer consecutive afterwards.
        resampled = resample(samples, starts, resample_hz)
        samples, starts = resampled.frame, resampled.starts
    channels = live_channels(rig)
    basis = ContactBasis.of(contact, tare_noise_counts=tare_noise_counts)
    frame, masks = label_with_contact(
        samples, sensor_to_tcp=rig.sensor_to_tcp, config=label, pressure_channels=channels, contact=basis
    )
    codes = frame.get_column("status").to_physical().to_numpy()
    check = check_contact(
        masks,
        usable=(codes != STATUSES.index("non_finite")) & (codes != STATUSES.index("robot_invalid")),
        stamp_ns=frame.get_column("stamp_ns").to_numpy().astype(np.int64),
        period_ns=1e9 / (resample_hz or rate),
        basis=basis,
        config=label,
    )
    conditions = TrialConditions.from_trial(trial)
    frame = attach_maneuver(annotate(frame, conditions, label), maneuver)
    invalid_rows = frame.get_column("status").to_physical().to_numpy() == STATUSES.index("non_finite")
    invalid = dict.fromkeys((*INVALID_FIELDS, "total"), 0)
    if invalid_rows.any():  # which fields, for the card and the messages (rare, so only then)
        invalid = counts(non_finite(samples, channels)) | {"total": int(invalid_rows.sum())}
    starts = cut_at_invalid(starts, invalid_rows)
    frame = frame.with_columns(pl.Series("segment", segment_ids(starts)))
    ends = window_ends(frame.get_column("labelled").to_numpy(), starts, window.length)
    return LabelledTrial(
        conditions=conditions,
        frame=frame.select(SAMPLE_COLUMNS),
        window_ends=ends,
        frame_rate_hz=rate,
        invalid=invalid,
        contact=check,
    )
