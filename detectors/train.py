"""Training a shipped detector on an exported dataset (`slipkit train`).

`psd` needs only NumPy/SciPy (its threshold sweep, `detectors.psd`); `tcn` trains with JAX and
optax, the optional extra `slipkit[train]` (`detectors.train_tcn`, imported only here and only
when asked), and saves weights that `detectors.tcn` runs in plain NumPy.
"""

from __future__ import annotations

import importlib.util
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from detectors.dataset import TrainingData, frame_rate_hz, open_split
from detectors.errors import DatasetError, ModelFileError, TrainingError
from detectors.psd import PsdConfig, train_psd

log = logging.getLogger(__name__)
DETECTORS = ("tcn", "psd")
EXTRA_HINT = "training needs the optional extra: pip install 'slipkit[train]'"


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How to train (the TCN's recipe; `psd` uses only `detector`)."""

    detector: str = "tcn"
    epochs: int = 60
    seed: int = 0
    patience: int = 8  # epochs without a lower validation loss before stopping
    batch_size: int = 128
    learning_rate: float = 1e-3
    augment: bool = True  # x-flip, y-flip and 180-degree rotation of the 2x3 layout
    # Remove each window's per-channel mean before normalising: the load level follows the normal
    # force, not slip, and a model that keys on it fails at forces it was not trained at.
    centre: bool = True

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise TrainingError(f"--detector: can train {' or '.join(DETECTORS)}, not {self.detector!r}")
        for name in ("epochs", "patience", "batch_size"):
            if getattr(self, name) < 1:
                raise TrainingError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.seed < 2**32:
            raise TrainingError(f"--seed must be in 0..2**32-1, got {self.seed}")
        if not self.learning_rate > 0:
            raise TrainingError(f"the learning rate must be > 0, got {self.learning_rate}")


@dataclass(frozen=True)
class EpochStats:
    """One epoch's figures, as the progress hook sees them."""

    epoch: int  # 1-based
    epochs: int  # the most that will run
    train_loss: float
    train_accuracy: float
    val_loss: float
    val_accuracy: float
    best_epoch: int
    seconds: float


class EpochHook(Protocol):
    def on_start(self, train_windows: int, val_windows: int) -> None:
        """The data passed its checks; the first epoch (and its compilation) begins."""

    def on_epoch(self, stats: EpochStats) -> None: ...


@dataclass(frozen=True)
class TrainResult:
    path: Path
    sha256: str
    card: dict[str, Any]


def _data(dataset: Path) -> TrainingData:
    train, val = open_split(dataset, "train"), open_split(dataset, "val")
    if len(train) == 0 or len(val) == 0:
        empty = "train" if len(train) == 0 else "val"
        raise DatasetError(f"{dataset}: the {empty} split has no windows; training needs train and val")
    if len(set(np.unique(train.labels).tolist())) < 2:
        raise DatasetError(f"{dataset}: the train split holds windows of one class only")
    if train.window != val.window:
        raise DatasetError(
            f"{dataset}: train and val windows differ ({train.window} vs {val.window} samples)"
        )
    return TrainingData(dataset=dataset, train=train, val=val, rate_hz=frame_rate_hz(dataset))


def jax_available() -> bool:
    return all(importlib.util.find_spec(name) is not None for name in ("jax", "optax"))


def train(
    dataset: Path,
    output: Path,
    config: TrainConfig,
    *,
    overwrite: bool = False,
    progress: EpochHook | None = None,
) -> TrainResult:
    """Train `config.detector` on the dataset's train split (early stopping on val) into `output`."""
    if output.exists() and not overwrite:
        raise ModelFileError(f"{output} exists; pass --force to replace it")
    if output.is_dir():
        raise ModelFileError(f"{output} is a directory; name a model file (.npz)")
    if not output.parent.is_dir():
        raise ModelFileError(f"{output.parent}: no such directory for the model file")
    if config.detector == "tcn" and not jax_available():
        raise TrainingError(EXTRA_HINT)
    data = _data(dataset)
    if config.detector == "psd":
        card = train_psd(data, output, PsdConfig())
    else:
        from detectors.train_tcn import train_tcn

        card = train_tcn(data, output, config, progress)
    from detectors.modelfile import load_model

    model = load_model(output, config.detector)
    log.info("trained %s on %s -> %s", config.detector, dataset, output)
    return TrainResult(path=output, sha256=model.sha256, card=card)
