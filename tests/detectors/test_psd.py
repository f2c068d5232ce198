"""The PSD threshold detector: band power against Parseval, the sweep against brute force, and a fit
that separates vibrating from quiet windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detectors.dataset import open_split
from detectors.errors import DatasetError
from detectors.modelfile import load_model
from detectors.psd import PsdConfig, PsdDetector, band_powers, f1_score, fit_psd, sweep_threshold
from detectors.registry import load_detector
from detectors.train import TrainConfig, train
from tests.detectors.conftest import RATE_HZ, synthetic_windows, write_windows_dataset


def test_band_power_of_a_sine_is_its_variance_and_a_ramp_has_none() -> None:
    t = np.arange(100) / RATE_HZ
    windows = np.zeros((3, 100, 6), np.float32)
    windows[0, :, 2] = 4.0 * np.sin(2 * np.pi * 25.0 * t)  # power A^2 / 2 = 8 counts^2
    windows[1, :, :] = 500.0 + 30.0 * t[:, None]  # the load rising: no vibration
    windows[2, :, 0] = 4.0 * np.sin(2 * np.pi * 3.0 * t)  # below the band
    power = band_powers(windows, RATE_HZ, (10.0,), segment=50)[0]
    assert power[0] == pytest.approx(8.0, rel=0.1)
    assert power[1] < 1e-6
    assert power[2] < 0.05 * power[0]


def test_the_sweep_finds_the_best_f1_of_every_possible_threshold() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        labels = rng.integers(0, 2, 60)
        labels[:2] = [0, 1]
        power = np.round(rng.gamma(2.0, 1.0 + labels, 60), 1)  # ties included
        threshold, best = sweep_threshold(power, labels)
        brute = max(f1_score(power > c, labels) for c in np.unique(power) - 1e-9)
        assert best == pytest.approx(brute)
        assert f1_score(power > threshold, labels) == pytest.approx(best)


def test_the_sweep_needs_both_classes() -> None:
    with pytest.raises(ValueError, match="both classes"):
        sweep_threshold(np.ones(5), np.ones(5, np.int8))


def test_fit_separates_vibration_from_quiet_windows(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    root = write_windows_dataset(
        tmp_path / "ds",
        {
            "train": synthetic_windows(400, rng),
            "val": synthetic_windows(200, rng),
            "test": synthetic_windows(400, rng),
        },
    )
    fit = fit_psd(open_split(root, "train"), RATE_HZ, PsdConfig())
    # The sway (<= 1 Hz) leaks into the lowest band; the fit must pick a band above it.
    assert fit.band_low_hz >= 5.0 and fit.train_f1 > 0.95
    result = train(root, tmp_path / "psd.npz", TrainConfig(detector="psd"))
    assert result.card["threshold"] == pytest.approx(fit.threshold) and result.card["val_f1"] > 0.9
    detector = load_detector("psd", tmp_path / "psd.npz", window=100)
    test = open_split(root, "test")
    probability = detector.predict(test.windows(slice(None)))
    assert probability.dtype == np.float32 and probability.shape == (400,)
    assert f1_score(probability > 0.5, test.labels) > 0.9
    assert isinstance(detector, PsdDetector)
    power = detector.band_power(test.windows(slice(None)))
    quiet, ringing = np.median(power[test.labels == 0]), np.median(power[test.labels == 1])
    assert quiet < detector.threshold < ringing
    # 0.5 exactly at the threshold, monotone in the band power.
    order = np.argsort(power)
    assert np.all(np.diff(probability[order]) >= 0)
    assert np.all((probability > 0.5) == (power > detector.threshold))


def test_psd_on_an_exported_dataset(vibration_dataset: Path, tmp_path: Path) -> None:
    result = train(vibration_dataset, tmp_path / "psd.npz", TrainConfig(detector="psd"))
    model = load_model(tmp_path / "psd.npz", "psd", window=100)
    assert model.meta["card"]["dataset_sha256"] == result.card["dataset_sha256"]
    test = open_split(vibration_dataset, "test")
    probability = load_detector("psd", tmp_path / "psd.npz").predict(test.windows(slice(None)))
    # Windows just after a slip starts or stops mix both kinds of samples: far from perfect,
    # well above chance.
    assert f1_score(probability > 0.5, test.labels) > 0.7


def test_training_without_a_val_split_is_refused(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    root = write_windows_dataset(tmp_path / "ds", {"train": synthetic_windows(20, rng)})
    with pytest.raises(DatasetError, match="no 'val' split"):
        train(root, tmp_path / "m.npz", TrainConfig(detector="psd"))
