"""A trivial detector for the evaluation tests: slip when the last samples' counts vary.

It is not a slip detector worth measuring; it answers deterministically from its input, so the
evaluation's figures can be checked against an independent computation on the same windows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detectors.base import F32, DetectorIdentity, DetectorInput


class VarianceDetector:
    """Probability = 1 - exp(-(std of the last `tail` samples, mean over channels) / scale)."""

    def __init__(self, model: Path | None = None, *, window: int = 100, tail: int = 10, scale: float = 2.0):
        self._input = DetectorInput(window=window)
        self.tail = tail
        self.scale = scale
        self._identity = DetectorIdentity(
            name="tests.detectors.tiny:VarianceDetector",
            model_path=str(model) if model else "",
            details={"tail": str(tail), "scale": str(scale)},
        )

    @property
    def input(self) -> DetectorInput:
        return self._input

    @property
    def identity(self) -> DetectorIdentity:
        return self._identity

    def predict(self, windows: F32) -> F32:
        spread = windows[:, -self.tail :, :].std(axis=1).mean(axis=1)
        out: F32 = (1.0 - np.exp(-spread / self.scale)).astype(np.float32)
        return out


def short_window(model: Path | None) -> VarianceDetector:
    """The same detector for windows of 50 samples (another window length than the data's)."""
    return VarianceDetector(model, window=50)
