"""`slipkit train` as a user runs it; its TCN run is the suite's one real training: a tiny model
trained on an export of simulated trials, saved, reloaded and scored on the held-out test split."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from detectors.dataset import dataset_sha256, open_split
from detectors.modelfile import load_model
from detectors.psd import f1_score
from detectors.registry import load_detector
from detectors.tcn import TcnShape, parameter_count
from tests.cli import assert_clean_error, slipkit


@pytest.mark.slow
def test_train_a_tcn_reload_it_and_beat_chance_on_the_test_split(small_dataset: Path, tmp_path: Path) -> None:
    pytest.importorskip("jax")
    model = tmp_path / "tcn.npz"
    proc = slipkit(
        "train",
        str(small_dataset),
        "-o",
        str(model),
        "--epochs",
        "3",
        "--seed",
        "5",
        "--batch-size",
        "32",
        "--patience",
        "2",
    )
    assert proc.code == 0, proc
    assert "epoch   1: loss" in proc.err and "val loss" in proc.err
    assert "parameters" in proc.out and str(parameter_count(TcnShape(window=50))) in proc.out
    card = load_model(model, "tcn").meta["card"]
    assert card["dataset_sha256"] == dataset_sha256(small_dataset)
    assert card["seed"] == 5 and card["epochs"] == 3 and 1 <= card["best_epoch"] <= card["epochs_run"] <= 3
    assert all(len(curve) == card["epochs_run"] for curve in card["curves"].values())
    assert card["augmentation"] == ["identity", "flip_x", "flip_y", "rotate_180"]
    assert card["parameters"] == parameter_count(TcnShape(window=50)) and card["wall_s"] > 0
    json.dumps(card)  # the card is plain JSON

    detector = load_detector("tcn", model, window=50)
    test = open_split(small_dataset, "test")
    probability = detector.predict(test.windows(slice(None)))
    accuracy = float(np.mean((probability > 0.5) == (test.labels > 0)))
    print(f"held-out accuracy {accuracy:.3f}, F1 {f1_score(probability > 0.5, test.labels):.3f}")
    assert accuracy > 0.75  # chance is 0.5 on the balanced split
    refused = slipkit("train", str(small_dataset), "-o", str(model), "--epochs", "1")
    assert_clean_error(refused, "exists; pass --force to replace it")


def test_train_psd_and_a_missing_dataset(vibration_dataset: Path, tmp_path: Path) -> None:
    model = tmp_path / "psd.npz"
    proc = slipkit("train", str(vibration_dataset), "-o", str(model), "--detector", "psd")
    assert proc.code == 0, proc
    assert "threshold" in proc.out and "val F1" in proc.out
    assert load_detector("psd", model, window=100).identity.model_sha256 == load_model(model, "psd").sha256

    assert_clean_error(
        slipkit("train", str(tmp_path / "missing"), "-o", str(tmp_path / "m.npz"), "--detector", "psd"),
        "no such dataset directory",
    )
    assert not (tmp_path / "m.npz").exists()
