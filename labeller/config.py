"""Frozen, validated settings of labelling, windowing and export (written into every dataset)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, ClassVar

from labeller.errors import LabelConfigError

SPLITS = ("train", "val", "test")


class Balance(StrEnum):
    """How windows are balanced between the slip and no-slip classes, in each split."""

    UNDERSAMPLE = "undersample"  # seeded random under-sampling to the smallest class
    NONE = "none"  # keep every valid window
    PER_CONDITION = "per-condition"  # under-sample within each condition group


class Format(StrEnum):
    """Dataset output formats."""

    PARQUET = "parquet"  # Hive-partitioned samples, windows index, trials
    NPY = "npy"  # uncompressed, memory-mappable .npy window tensors per split
    MAT = "mat"  # the thesis training code's per-trial data.mat tree


class NpyLayout(StrEnum):
    """How the npy format stores a split's windows (labeller.export_npy)."""

    SAMPLES = "samples"  # each sample once (M, 6) plus a window index: ~40x smaller at W = 100
    WINDOWS = "windows"  # every window materialised (N, W, 6), as before issue 16


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise LabelConfigError(f"{name} must be a finite number > 0, got {value!r}.")


@dataclass(frozen=True, kw_only=True)
class LabelConfig:
    """The label rule: slip if tangential speed > slip_speed_mps or |omega_z| > slip_omega_radps.

    A sample is labelled only if the robot state is valid and finite, the tangential speed is below
    invalid_speed_mps, and it is in contact (labeller.contact): the normal force magnitude is at
    least contact_force_n (after the trial's force zeroing) and the mean |zeroed counts| of the live
    barometers at least barometer_noise_counts. A trial whose force and barometers disagree for
    longer than contact_disagreement_s is flagged.
    """

    slip_speed_mps: float = 0.003
    slip_omega_radps: float = 0.2
    invalid_speed_mps: float = 0.3
    contact_force_n: float = 0.5
    # issue 14: 3 x the MPL115A2's Padc noise (~1 count rms); in air ~0.8, at 0.5 N ~10
    barometer_noise_counts: float = 3.0
    contact_disagreement_s: float = 0.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _positive(f"label.{f.name}", getattr(self, f.name))
        if self.slip_speed_mps >= self.invalid_speed_mps:
            raise LabelConfigError(
                f"label.slip_speed_mps ({self.slip_speed_mps}) must be below "
                f"label.invalid_speed_mps ({self.invalid_speed_mps})."
            )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy of the settings."""
        return dataclasses.asdict(self)


@dataclass(frozen=True, kw_only=True)
class WindowConfig:
    """Windows of `length` samples labelled by their last sample, cut at gaps and invalid samples.

    A gap is a stamp difference above gap_factor x the trial's frame period (its median stamp step),
    or a takktile_seq jump; an invalid sample is one with a non-finite value (labeller.validity).
    """

    length: int = 100
    gap_factor: float = 1.5

    MAX_LENGTH: ClassVar[int] = 10_000  # 100 s at 100 Hz; far longer windows only exhaust memory

    def __post_init__(self) -> None:
        if not 1 <= self.length <= self.MAX_LENGTH:
            raise LabelConfigError(
                f"window.length must be within 1..{self.MAX_LENGTH} samples, got {self.length}."
            )
        if not (math.isfinite(self.gap_factor) and self.gap_factor > 1.0):
            raise LabelConfigError(f"window.gap_factor must be > 1, got {self.gap_factor!r}.")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy of the settings."""
        return dataclasses.asdict(self)


@dataclass(frozen=True, kw_only=True)
class Holdout:
    """A held-out condition: trials whose `key` is one of `values` go to the test split only."""

    key: str
    values: tuple[str, ...]

    KEYS: ClassVar[tuple[str, ...]] = (
        "curvature",
        "direction",
        "force",
        "material",
        "maneuver",
        "speed",
        "surface",
        "trial",
    )

    def __post_init__(self) -> None:
        if self.key not in self.KEYS:
            raise LabelConfigError(f"holdout key must be one of {', '.join(self.KEYS)}, got {self.key!r}.")
        if not self.values or any(not v for v in self.values):
            raise LabelConfigError(f"holdout {self.key} needs at least one non-empty value.")

    @classmethod
    def parse(cls, text: str) -> Holdout:
        """Parse `KEY=VALUE[,VALUE...]`, e.g. `surface=sphere` or `speed=5cmps,10cmps`."""
        key, sep, values = text.partition("=")
        if not sep:
            raise LabelConfigError(f"holdout must look like KEY=VALUE (e.g. surface=sphere), got {text!r}.")
        return cls(key=key.strip(), values=tuple(v.strip() for v in values.split(",")))

    def to_text(self) -> str:
        """The `KEY=VALUE,...` form."""
        return f"{self.key}={','.join(self.values)}"


@dataclass(frozen=True, kw_only=True)
class ExportConfig:
    """Everything that determines a dataset's content (with the input trials)."""

    label: LabelConfig = field(default_factory=LabelConfig)
    window: WindowConfig = field(default_factory=WindowConfig)
    balance: Balance = Balance.UNDERSAMPLE
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    holdout: tuple[Holdout, ...] = ()
    seed: int = 0
    formats: tuple[Format, ...] = (Format.PARQUET, Format.NPY)
    strict: bool = False
    npy_kpa: bool = False
    npy_layout: NpyLayout = NpyLayout.SAMPLES
    resample_hz: float | None = None  # resample every trial onto this frame rate first
    include_aborted: bool = False  # also read the aborted/ and rejected/ folders of input directories
    include_bad: bool = False  # also export the trials marked bad (`slipkit mark --bad`)
    windows_per_batch: int = 4096
    threads: int = 2  # trials labelled concurrently; never changes the output

    MAX_RESAMPLE_HZ: ClassVar[float] = 1000.0  # ten times the TakkTile's fastest frame rate

    def __post_init__(self) -> None:
        if len(self.split) != 3 or any(not (math.isfinite(f) and f >= 0) for f in self.split):
            raise LabelConfigError(f"split must be three fractions >= 0, got {self.split!r}.")
        if abs(sum(self.split) - 1.0) > 1e-6 or self.split[0] <= 0:
            raise LabelConfigError(f"split fractions must sum to 1 with train > 0, got {self.split!r}.")
        if not self.formats:
            raise LabelConfigError("at least one export format is needed (parquet, npy, mat).")
        if len(set(self.formats)) != len(self.formats):
            raise LabelConfigError(f"export formats repeat: {[str(f) for f in self.formats]}.")
        if not 0 <= self.seed < 2**63:
            raise LabelConfigError(f"seed must be in 0..2**63-1, got {self.seed}.")
        if not 1 <= self.threads <= 64:
            raise LabelConfigError(f"threads must be within 1..64, got {self.threads}.")
        if self.windows_per_batch < 1:
            raise LabelConfigError(f"windows_per_batch must be >= 1, got {self.windows_per_batch}.")
        if self.resample_hz is not None and not (
            math.isfinite(self.resample_hz) and 0 < self.resample_hz <= self.MAX_RESAMPLE_HZ
        ):
            raise LabelConfigError(
                f"resample_hz must be a rate in (0, {self.MAX_RESAMPLE_HZ:g}] Hz, got {self.resample_hz!r}."
            )
        keys = [h.key for h in self.holdout]
        if len(set(keys)) != len(keys):
            raise LabelConfigError("each holdout key may be given once (list values with commas).")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready copy of the settings, as written into the dataset card."""
        return {
            "label": self.label.to_dict(),
            "window": self.window.to_dict(),
            "balance": str(self.balance),
            "split": list(self.split),
            "holdout": [h.to_text() for h in self.holdout],
            "seed": self.seed,
            "formats": [str(f) for f in self.formats],
            "strict": self.strict,
            "npy_kpa": self.npy_kpa,
            "npy_layout": str(self.npy_layout),
            "resample_hz": self.resample_hz,
            "include_aborted": self.include_aborted,
            "include_bad": self.include_bad,
        }
