"""`psd`: the classical power-spectral-density threshold detector (after Holweg et al.).

Slip makes the fingertip's rubber vibrate (stick-slip, texture), which shows as power at high
frequencies in the barometers while a static grasp has only sensor noise there. Per window:

1. Welch's PSD of each channel (Hann segments of `segment` samples, half overlap), each segment
   linearly detrended so the load's level and slow drift carry no power;
2. the band power: the PSD integrated over [band low, Nyquist] and summed over the six channels;
3. probability = power / (power + threshold): monotone in power, 0.5 exactly at the threshold.

Fitting (the detector's "training") sweeps, on the training split, every candidate band's
threshold over all cut points between consecutive sorted band powers, and keeps the band and
threshold with the highest F1 of the rule "slip if power > threshold" (ties: the lower band edge
first, then the lower threshold); the threshold is the geometric mean of the two powers at the cut.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import signal

from detectors.base import F32, N_CHANNELS, DetectorIdentity, DetectorInput
from detectors.dataset import SplitWindows, TrainingData, dataset_sha256
from detectors.errors import ModelFileError
from detectors.modelfile import FromModelFile, ModelFile, save_model

F64 = npt.NDArray[np.float64]
KIND = "psd"
CHUNK = 4096  # windows per PSD batch while fitting: bounded memory on any dataset


@dataclass(frozen=True, kw_only=True)
class PsdConfig:
    """The PSD estimate and the candidate bands the fit chooses from (upper edge: Nyquist)."""

    segment: int = 50  # samples per Welch segment (0.5 s at 100 Hz: 2 Hz resolution)
    band_lows_hz: tuple[float, ...] = (2.0, 5.0, 10.0, 20.0, 30.0)

    def __post_init__(self) -> None:
        if self.segment < 4 or not self.band_lows_hz or any(b <= 0 for b in self.band_lows_hz):
            raise ValueError(f"a PSD segment needs >= 4 samples and bands > 0 Hz, got {self}")


def band_powers(windows: F32, rate_hz: float, band_lows_hz: tuple[float, ...], segment: int) -> F64:
    """(B, W, C) windows -> (len(band_lows_hz), B) band power summed over channels [counts^2]."""
    nperseg = min(segment, windows.shape[1])
    freqs, pxx = signal.welch(
        np.asarray(windows, dtype=np.float64), fs=rate_hz, nperseg=nperseg, detrend="linear", axis=1
    )
    df = float(freqs[1] - freqs[0])
    per_freq = pxx.sum(axis=2)  # (B, F): summed over channels
    out = np.empty((len(band_lows_hz), windows.shape[0]))
    for k, low in enumerate(band_lows_hz):
        out[k] = per_freq[:, freqs >= low].sum(axis=1) * df
    return out


def sweep_threshold(power: F64, labels: npt.NDArray[np.integer]) -> tuple[float, float]:
    """The threshold maximising F1 of "slip if power > threshold", and that F1."""
    order = np.argsort(-power, kind="stable")
    p = power[order]
    y = (labels[order] > 0).astype(np.int64)
    positives = int(y.sum())
    if positives in {0, y.size}:
        raise ValueError("the threshold sweep needs windows of both classes")
    tp = np.cumsum(y)
    k = np.arange(1, p.size + 1)
    f1 = 2.0 * tp / (k + positives)
    # A cut after the k-th window is possible only where the next power is strictly lower.
    valid = np.append(p[:-1] > p[1:], True)
    f1 = np.where(valid, f1, -1.0)
    best = int(np.argmax(f1[::-1]))  # the last maximum: the lowest threshold among ties
    best = p.size - 1 - best
    upper = max(float(p[best]), 1e-300)
    lower = float(p[best + 1]) if best + 1 < p.size else upper / 2.0
    return float(np.sqrt(upper * max(lower, 1e-300))), float(f1[best])


@dataclass(frozen=True)
class PsdFit:
    """The fit's outcome: the chosen band and threshold and every candidate's best F1."""

    band_low_hz: float
    threshold: float
    train_f1: float
    candidates: dict[str, float]  # band low edge (Hz, as text) -> best train F1


def fit_psd(train: SplitWindows, rate_hz: float, config: PsdConfig) -> PsdFit:
    """Sweep every candidate band's threshold on the training split (see the module docstring)."""
    labels = np.asarray(train.labels)
    powers = np.empty((len(config.band_lows_hz), len(train)))
    for start in range(0, len(train), CHUNK):
        stop = min(start + CHUNK, len(train))
        powers[:, start:stop] = band_powers(
            train.windows(slice(start, stop)), rate_hz, config.band_lows_hz, config.segment
        )
    results = [sweep_threshold(powers[k], labels) for k in range(len(config.band_lows_hz))]
    best = max(range(len(results)), key=lambda k: (results[k][1], -k))
    return PsdFit(
        band_low_hz=config.band_lows_hz[best],
        threshold=results[best][0],
        train_f1=results[best][1],
        candidates={f"{low:g}": f1 for low, (_, f1) in zip(config.band_lows_hz, results, strict=True)},
    )


def f1_score(predicted: npt.NDArray[np.bool_], labels: npt.NDArray[np.integer]) -> float:
    """F1 of boolean predictions against 0/1 labels (0 when nothing is predicted or present)."""
    truth = labels > 0
    tp = int(np.sum(predicted & truth))
    denominator = int(predicted.sum() + truth.sum())
    return 2.0 * tp / denominator if denominator else 0.0


def train_psd(data: TrainingData, output: Path, config: PsdConfig) -> dict[str, Any]:
    """Fit the PSD detector on the train split, score it on val, write its model file; returns the card."""
    started = time.perf_counter()
    dataset, train, val, rate_hz = data.dataset, data.train, data.val, data.rate_hz
    fit = fit_psd(train, rate_hz, config)
    band = (fit.band_low_hz, rate_hz / 2.0)
    val_power = np.concatenate(
        [
            band_powers(val.windows(slice(s, min(s + CHUNK, len(val)))), rate_hz, (band[0],), config.segment)[
                0
            ]
            for s in range(0, len(val), CHUNK)
        ]
    )
    card: dict[str, Any] = {
        "detector": KIND,
        "dataset_sha256": dataset_sha256(dataset),
        "dataset": str(dataset),
        "rule": "slip if the band power summed over channels > threshold; sweep maximising train F1",
        "band_hz": list(band),
        "threshold": fit.threshold,
        "train_f1": fit.train_f1,
        "val_f1": f1_score(val_power > fit.threshold, np.asarray(val.labels)),
        "candidate_train_f1": fit.candidates,
        "train_windows": len(train),
        "val_windows": len(val),
        "wall_s": round(time.perf_counter() - started, 3),
    }
    save_model(
        output,
        kind=KIND,
        window=train.window,
        channels=range(N_CHANNELS),
        arrays={
            "threshold": np.float64(fit.threshold),
            "band_hz": np.asarray(band, dtype=np.float64),
            "segment": np.int64(config.segment),
            "rate_hz": np.float64(rate_hz),
        },
        normalisation={"detrend": "linear per Welch segment", "units": "zeroed counts"},
        card=card,
    )
    return card


class PsdDetector(FromModelFile):
    """The PSD threshold detector of a model file (`slipkit train --detector psd`)."""

    KIND = KIND

    def __init__(self, model: ModelFile) -> None:
        self._threshold = float(model.array("threshold"))
        band = model.array("band_hz")
        self._band_low = float(band[0])
        self._segment = int(model.array("segment"))
        rate = float(model.array("rate_hz"))
        if not (self._threshold > 0 and np.isfinite(self._threshold) and rate > 0):
            raise ModelFileError(f"{model.path}: a PSD model needs a threshold > 0 and a rate > 0")
        self._input = DetectorInput(window=model.window, channels=model.channels, rate_hz=rate)
        self._identity = DetectorIdentity(
            name=KIND,
            model_path=str(model.path),
            model_sha256=model.sha256,
            details={"threshold": f"{self._threshold:.6g}", "band_hz": f"{band[0]:g}-{band[1]:g}"},
        )

    @property
    def threshold(self) -> float:
        return self._threshold

    def band_power(self, windows: F32) -> F64:
        """(B, W, 6) -> (B,) the band power the threshold is compared with."""
        if windows.ndim != 3 or windows.shape[1:] != (self._input.window, N_CHANNELS):
            raise ValueError(f"expected windows (B, {self._input.window}, {N_CHANNELS}), got {windows.shape}")
        power: F64 = band_powers(windows, self._input.rate_hz, (self._band_low,), self._segment)[0]
        return power

    def predict(self, windows: F32) -> F32:
        power = self.band_power(windows)
        out: F32 = (power / (power + self._threshold)).astype(np.float32)
        return out
