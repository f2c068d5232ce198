"""Small detectors for the live-detection tests, loadable as `tests.detectors.plugins:NAME`
(each is called as `NAME(model)`, like any plug-in). Their answers are cheap to recompute from a
trial's /sync/sample, so a test can check each recorded output against the window it names."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from detectors.base import DetectorIdentity, DetectorInput

F32 = npt.NDArray[np.float32]
WINDOW = 20
SCALE = 4.0  # counts: the trend's scale in the logistic


def trend_probability(windows: F32) -> F32:
    """Logistic of the change over each window (last minus first sample, summed over channels):
    it depends on which samples a window holds and in which order."""
    change = (windows[:, -1, :] - windows[:, 0, :]).sum(axis=1, dtype=np.float64)
    out: F32 = (1.0 / (1.0 + np.exp(-change / SCALE))).astype(np.float32)
    return out


class TrendDetector:
    """Answers `trend_probability`; `delay_s` sleeps in every predict (a slow detector)."""

    delay_s = 0.0

    def __init__(self, model: Path | None = None) -> None:
        self.model = model
        self.calls = 0

    @property
    def input(self) -> DetectorInput:
        return DetectorInput(window=WINDOW)

    @property
    def identity(self) -> DetectorIdentity:
        path = str(self.model) if self.model is not None else ""
        return DetectorIdentity(name=f"tests.detectors.plugins:{type(self).__name__}", model_path=path,
                                model_sha256="0" * 64, details={"scale": str(SCALE)})  # fmt: skip

    def predict(self, windows: F32) -> F32:
        self.calls += 1
        if self.delay_s:
            time.sleep(self.delay_s)
        return trend_probability(windows)


class SlowDetector(TrendDetector):
    """50 ms per predict: it cannot keep up with 100 windows a second one by one."""

    delay_s = 0.05


class RaisingDetector(TrendDetector):
    """Raises from its fourth predict on (the first is the runner's warm-up)."""

    def predict(self, windows: F32) -> F32:
        if self.calls >= 3:
            raise RuntimeError("the model fell over")
        return super().predict(windows)


class HangingDetector(TrendDetector):
    """Never returns from its third predict."""

    def predict(self, windows: F32) -> F32:
        if self.calls >= 2:
            while True:
                time.sleep(3600)
        return super().predict(windows)


class BadShapeDetector(TrendDetector):
    """Answers one value too many."""

    def predict(self, windows: F32) -> F32:
        return np.zeros(len(windows) + 1, dtype=np.float32)


class FailingStartDetector(TrendDetector):
    """Cannot predict at all (its model is missing in the child)."""

    def predict(self, windows: F32) -> F32:
        raise FileNotFoundError(os.path.join("nowhere", "weights.npz"))
