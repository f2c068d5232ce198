"""The detector protocol: what every detector (shipped or a plug-in) offers.

Input is what the dataset exports hold: `pressure_zeroed_counts` of the six barometers, channels
0..5 in the documented order, float32, shape (batch, window, 6), oldest sample first. A detector
normalises its input itself (its normalisation is part of its model), so callers never do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]

#: The input channels every detector reads: the six barometers' zeroed counts.
INPUT_CHANNEL = "pressure_zeroed_counts"
N_CHANNELS = 6


@dataclass(frozen=True, slots=True)
class DetectorInput:
    """The windows a detector consumes: `window` samples of `channels` (indices 0..5)."""

    window: int
    channels: tuple[int, ...] = tuple(range(N_CHANNELS))
    rate_hz: float = 100.0


@dataclass(frozen=True, slots=True)
class DetectorIdentity:
    """Who answered: recorded in a trial's metadata and in every evaluation report."""

    name: str  # "psd", "tcn", or the plug-in's `module:attribute`
    model_path: str = ""  # "" for a detector without a model file
    model_sha256: str = ""
    details: dict[str, str] = field(default_factory=dict)  # e.g. the threshold, parameter count

    def as_metadata(self) -> dict[str, str]:
        """Flat string map for an MCAP metadata record."""
        return {
            "name": self.name,
            "model_path": self.model_path,
            "model_sha256": self.model_sha256,
            **{f"detail.{k}": v for k, v in self.details.items()},
        }


@runtime_checkable
class Detector(Protocol):
    """A slip detector. `predict` must be safe to call from one thread other than the caller's."""

    @property
    def input(self) -> DetectorInput: ...

    @property
    def identity(self) -> DetectorIdentity: ...

    def predict(self, windows: F32) -> F32:
        """Slip probability in [0, 1] per window: (batch, window, 6) -> (batch,)."""
        ...
