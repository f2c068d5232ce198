"""Training: the recipe's parts (augmentation, class weights, normalisation) and its refusals. The
real training run is `test_cli.py`'s (one TCN training for the whole suite)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from detectors.dataset import dataset_sha256, open_split
from detectors.errors import DatasetError, ModelFileError, TrainingError
from detectors.train import EXTRA_HINT, TrainConfig, train
from labeller.augment import flip_x, flip_y, rotate_180
from tests.detectors.conftest import synthetic_windows, write_windows_dataset


@pytest.fixture
def train_tcn() -> ModuleType:
    module: ModuleType = pytest.importorskip("detectors.train_tcn", reason="needs the train extra (JAX)")
    return module


def test_augmentation_draws_the_layouts_symmetries_per_window(train_tcn: ModuleType) -> None:
    rng = np.random.default_rng(0)
    windows = rng.standard_normal((200, 10, 6)).astype(np.float32)
    out = train_tcn.augment(windows, rng)
    velocity = np.zeros((10, 3))
    seen = set()
    for window, augmented in zip(windows, out, strict=True):
        images = [window] + [f(window, velocity)[0] for f in (flip_x, flip_y, rotate_180)]
        matches = [k for k, image in enumerate(images) if np.array_equal(image, augmented)]
        assert len(matches) == 1  # exactly one of identity, x-flip, y-flip, rotation
        seen.add(matches[0])
    assert seen == {0, 1, 2, 3}


def test_class_weights_balance_an_unbalanced_split(train_tcn: ModuleType) -> None:
    labels = np.array([0] * 30 + [1] * 10, np.int8)
    weights = train_tcn.class_weights(labels)
    np.testing.assert_allclose(weights, [40 / 60, 40 / 20])
    assert weights[0] * 30 == pytest.approx(weights[1] * 10)  # each class weighs the same in the loss
    np.testing.assert_allclose(train_tcn.class_weights(np.array([0, 1, 1, 0])), [1.0, 1.0])


def test_input_normalisation_is_the_train_splits_per_channel_mean_and_std(
    train_tcn: ModuleType, tmp_path: Path
) -> None:
    rng = np.random.default_rng(2)
    windows, labels = synthetic_windows(30, rng)
    windows[:, :, 4] = 7.0  # a dead channel: passes unscaled
    root = write_windows_dataset(tmp_path / "ds", {"train": (windows, labels)})
    split = open_split(root, "train")
    for centre in (False, True):
        x = windows.astype(np.float64)
        if centre:
            x = x - x.mean(axis=1, keepdims=True)
        flat = x.reshape(-1, 6)
        norm = train_tcn.input_normalisation(split, centre=centre)
        np.testing.assert_allclose(norm.mean, flat.mean(axis=0), rtol=1e-5, atol=1e-3)
        expected = flat.std(axis=0)
        expected[4] = 1.0
        np.testing.assert_allclose(norm.std, expected, rtol=1e-5)
        applied = norm.apply(windows).reshape(-1, 6)  # standardised: mean 0, std 1 per live channel
        np.testing.assert_allclose(applied.mean(axis=0), 0.0, atol=1e-3)
        np.testing.assert_allclose(applied.std(axis=0)[[0, 1, 2, 3, 5]], 1.0, rtol=1e-4)
    shifted = norm.apply(windows + np.float32(250.0))  # a centred model ignores the load level
    np.testing.assert_allclose(shifted, norm.apply(windows), atol=1e-3)


def test_training_refuses_a_missing_extra_an_existing_output_and_bad_data(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = np.random.default_rng(3)
    root = write_windows_dataset(
        tmp_path / "ds", {"train": synthetic_windows(20, rng), "val": synthetic_windows(10, rng)}
    )
    monkeypatch.setattr("detectors.train.jax_available", lambda: False)
    with pytest.raises(TrainingError) as info:
        train(root, tmp_path / "m.npz", TrainConfig())
    assert str(info.value) == EXTRA_HINT == "training needs the optional extra: pip install 'slipkit[train]'"
    (tmp_path / "m.npz").write_bytes(b"keep me")
    with pytest.raises(ModelFileError, match="exists; pass --force"):
        train(root, tmp_path / "m.npz", TrainConfig(detector="psd"))
    assert (tmp_path / "m.npz").read_bytes() == b"keep me"
    with pytest.raises(DatasetError, match="no such dataset directory"):
        train(tmp_path / "none", tmp_path / "n.npz", TrainConfig(detector="psd"))
    one_class = write_windows_dataset(
        tmp_path / "one",
        {"train": (synthetic_windows(4, rng)[0], np.zeros(4, np.int8)), "val": synthetic_windows(4, rng)},
    )
    with pytest.raises(DatasetError, match="one class only"):
        train(one_class, tmp_path / "o.npz", TrainConfig(detector="psd"))
    with pytest.raises(TrainingError, match="--epochs must be >= 1"):
        TrainConfig(epochs=0)


def test_the_dataset_hash_covers_the_card_and_the_windows(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    root = write_windows_dataset(tmp_path / "ds", {"train": synthetic_windows(6, rng)})
    before = dataset_sha256(root)
    assert before == dataset_sha256(root)
    labels = root / "npy" / "train" / "labels.npy"
    data = bytearray(labels.read_bytes())
    data[-1] ^= 1
    labels.write_bytes(bytes(data))
    assert dataset_sha256(root) != before
