"""Per-sample annotations: slip direction sector, and the trial's conditions (pure, no I/O).

Direction sectors follow the prior training code (docs/hardware.md §4): class k = 1..8 is centred at
atan2(vy, vx) + pi = (k - 1) x 45 deg; odd classes are the primary axes (+-x, +-y), even classes the
oblique diagonals; 0 means no translational slip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller.config import Holdout, LabelConfig
from labeller.label import enum_series
from schemas.metadata import TrialInfo

SECTORS = 8
DIRECTION_KINDS = ("none", "primary", "oblique")
DIRECTION_KIND_DTYPE = pl.Enum(DIRECTION_KINDS)
CURVATURES = ("planar", "sphere", "cylinder-x", "cylinder-y")
CURVATURE_DTYPE = pl.Enum(CURVATURES)

#: Columns `annotate` adds: the slip direction, the trial, its conditions.
DIRECTION_COLUMNS = ("direction_class", "direction_kind")
CONDITION_COLUMNS = (
    "curvature",
    "maneuver",
    "material",
    "speed_bin",
    "speed_mps",
    "direction_deg",
    "target_force_n",
)
ANNOTATION_COLUMNS = (*DIRECTION_COLUMNS, "trial", *CONDITION_COLUMNS)
#: Columns `attach_maneuver` adds.
MANEUVER_COLUMNS = ("maneuver_phase", "stroke_index")


def direction_class(
    vx_mps: npt.NDArray[np.float64], vy_mps: npt.NDArray[np.float64], slip_speed_mps: float
) -> npt.NDArray[np.int8]:
    """Sector 1..8 of the tangential velocity, 0 where its speed is not above the slip threshold."""
    angle = np.arctan2(vy_mps, vx_mps) + math.pi
    sector = np.floor(angle / (2 * math.pi / SECTORS) + 0.5).astype(np.int64) % SECTORS + 1
    moving = np.hypot(vx_mps, vy_mps) > slip_speed_mps
    return np.where(moving, sector, 0).astype(np.int8)


def direction_kind_codes(classes: npt.NDArray[np.int8]) -> npt.NDArray[np.int8]:
    """0 none, 1 primary (odd class), 2 oblique (even class): index into DIRECTION_KINDS."""
    c = classes.astype(np.int8)
    return np.where(c == 0, 0, np.where(c % 2 == 1, 1, 2)).astype(np.int8)


def speed_bin(speed_mps: float | None, angular_speed_radps: float | None = None) -> str:
    """The speed folder name of the thesis layout: 5cmps, 7cmps (7.5 cm/s), 10cmps; or Nradps."""
    if speed_mps is not None and speed_mps > 0:
        return f"{math.floor(speed_mps * 100 + 1e-6)}cmps"
    if angular_speed_radps is not None and angular_speed_radps > 0:
        return f"{angular_speed_radps:g}radps"
    return "0cmps"


def _number(text: str) -> float | None:
    cleaned = text.lower().removesuffix("n").removesuffix("deg").strip()
    try:
        return float(cleaned)
    except ValueError:
        return None


@dataclass(frozen=True, kw_only=True)
class TrialConditions:
    """The conditions of one trial, as used for stratification, holdout and the dataset card."""

    trial_id: str
    surface: str
    curvature: str
    maneuver: str
    material: str
    speed_bin: str
    speed_mps: float | None
    direction_deg: float | None
    target_force_n: float | None

    @classmethod
    def from_trial(cls, trial: TrialInfo) -> TrialConditions:
        """The conditions recorded in a trial's metadata."""
        return cls(
            trial_id=trial.trial_id,
            surface=trial.surface,
            curvature=trial.curvature_label,
            maneuver=trial.maneuver,
            material=trial.material,
            speed_bin=speed_bin(trial.speed_mps, trial.angular_speed_radps),
            speed_mps=trial.speed_mps,
            direction_deg=trial.direction_deg,
            target_force_n=trial.target_force_n,
        )

    @property
    def group(self) -> str:
        """The stratification group: curvature x maneuver."""
        return f"{self.curvature}/{self.maneuver}"

    def matches(self, holdout: Holdout) -> bool:
        """Whether this trial belongs to a held-out condition."""
        return any(self._matches_value(holdout.key, v) for v in holdout.values)

    def _matches_value(self, key: str, value: str) -> bool:
        text = {
            "curvature": self.curvature,
            "maneuver": self.maneuver,
            "material": self.material,
            "trial": self.trial_id,
        }
        if key in text:
            return text[key] == value
        if key == "surface":
            return value in (self.surface, self.curvature)
        if key == "speed":
            number = _number(value)
            return value == self.speed_bin or (
                number is not None
                and self.speed_mps is not None
                and math.isclose(number, self.speed_mps, abs_tol=1e-9)
            )
        number = _number(value)
        actual = self.target_force_n if key == "force" else self.direction_deg
        return number is not None and actual is not None and math.isclose(number, actual, abs_tol=1e-9)


def annotate(labelled: pl.DataFrame, conditions: TrialConditions, config: LabelConfig) -> pl.DataFrame:
    """A labelled frame (see label_samples) with the ANNOTATION_COLUMNS appended."""
    vx = labelled.get_column("sensor_vx_mps").to_numpy()
    vy = labelled.get_column("sensor_vy_mps").to_numpy()
    with np.errstate(invalid="ignore"):
        classes = direction_class(vx, vy, config.slip_speed_mps)
    kinds = enum_series("direction_kind", DIRECTION_KINDS, direction_kind_codes(classes))
    is_labelled = pl.col("labelled")
    return labelled.with_columns(
        pl.when(is_labelled).then(pl.Series(classes)).otherwise(None).alias("direction_class"),
        pl.when(is_labelled).then(kinds).otherwise(None).alias("direction_kind"),
        pl.lit(conditions.trial_id, dtype=pl.String).alias("trial"),
        pl.lit(conditions.curvature, dtype=CURVATURE_DTYPE).alias("curvature"),
        pl.lit(conditions.maneuver, dtype=pl.String).alias("maneuver"),
        pl.lit(conditions.material, dtype=pl.String).alias("material"),
        pl.lit(conditions.speed_bin, dtype=pl.String).alias("speed_bin"),
        pl.lit(conditions.speed_mps, dtype=pl.Float64).alias("speed_mps"),
        pl.lit(conditions.direction_deg, dtype=pl.Float64).alias("direction_deg"),
        pl.lit(conditions.target_force_n, dtype=pl.Float64).alias("target_force_n"),
    )


def attach_maneuver(samples: pl.DataFrame, maneuver: pl.DataFrame | None) -> pl.DataFrame:
    """Add `maneuver_phase` and `stroke_index` from the latest /maneuver/state at each sample.

    Both frames carry host-monotonic `stamp_ns`; samples before the first state get nulls. Without
    a maneuver frame the columns are added as nulls so every trial has the same schema.
    """
    if maneuver is None or maneuver.height == 0 or "stamp_ns" not in maneuver.columns:
        return samples.with_columns(
            pl.lit(None, dtype=pl.UInt8).alias("maneuver_phase"),
            pl.lit(None, dtype=pl.Int32).alias("stroke_index"),
        )
    states = maneuver.select(
        pl.col("stamp_ns").cast(pl.Int64).alias("_state_ns"),
        pl.col("phase").cast(pl.UInt8).alias("maneuver_phase"),
        pl.col("stroke_index").cast(pl.Int32),
    ).sort("_state_ns")
    keyed = samples.with_columns(pl.col("stamp_ns").cast(pl.Int64).alias("_sample_ns"))
    order_ok = keyed.get_column("_sample_ns").is_sorted()
    if not order_ok:
        keyed = keyed.with_row_index("_order").sort("_sample_ns")
    joined = keyed.join_asof(states, left_on="_sample_ns", right_on="_state_ns", strategy="backward")
    if not order_ok:
        joined = joined.sort("_order").drop("_order")
    return joined.drop("_sample_ns", "_state_ns", strict=False)
