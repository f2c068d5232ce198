"""Training the TCN with JAX and optax (the optional extra `slipkit[train]`).

Recipe (the thesis's where it is stated): the export's class-balanced windows, the loss weighted
by inverse class frequency as well (so an unbalanced export still trains balanced); per-channel
input normalisation from the training split, each window first centred on its own mean unless
`centre` is off (`detectors.tcn.Normalisation`); every training window mirrored at random by one of
identity, x-flip, y-flip or 180-degree rotation of the 2x3 layout (`labeller.augment`, raw counts
first, then normalised like real input: what a mirrored fingertip would read); Adam; shuffled
mini-batches; early stopping on the validation loss with `patience`, keeping the best epoch's
weights. Everything random comes from `seed` (NumPy), and XLA on CPU is deterministic.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
import optax

from detectors import tcn
from detectors.base import N_CHANNELS
from detectors.dataset import SplitWindows, TrainingData, dataset_sha256
from detectors.errors import TrainingError
from detectors.modelfile import save_model
from detectors.tcn import KIND, Normalisation, TcnShape, Weights, init_weights, parameter_count
from detectors.tcn_jax import Params, logits
from detectors.train import EpochHook, EpochStats, TrainConfig
from labeller.augment import CHANNEL_MAPS

F32 = npt.NDArray[np.float32]
#: Channel maps drawn per training window: identity and the three symmetries of the 2x3 layout.
AUGMENTATIONS = ("identity", "flip_x", "flip_y", "rotate_180")
AUGMENT_MAPS = np.array([tuple(range(N_CHANNELS)), *(CHANNEL_MAPS[n] for n in AUGMENTATIONS[1:])])
EVAL_BATCH = 1024  # validation windows per NumPy forward pass
IN_MEMORY_BYTES = 512 << 20  # a split up to this size is read into memory once, else per batch
STATS_CHUNK = 8192


def input_normalisation(split: SplitWindows, *, centre: bool) -> Normalisation:
    """Per-channel mean and standard deviation over every sample of the split's windows (each
    window centred on its own mean first when `centre`)."""
    total = np.zeros(N_CHANNELS)
    squares = np.zeros(N_CHANNELS)
    count = 0
    for start in range(0, len(split), STATS_CHUNK):
        x = split.windows(slice(start, start + STATS_CHUNK)).astype(np.float64)
        if centre:
            x -= x.mean(axis=1, keepdims=True)
        flat = x.reshape(-1, N_CHANNELS)
        total += flat.sum(axis=0)
        squares += (flat * flat).sum(axis=0)
        count += flat.shape[0]
    mean = total / max(count, 1)
    std = np.sqrt(np.maximum(squares / max(count, 1) - mean * mean, 0.0))
    std = np.where(std > 1e-6, std, 1.0)  # a dead (constant) channel passes unscaled
    return Normalisation(mean=mean.astype(np.float32), std=std.astype(np.float32), centre=centre)


def class_weights(labels: npt.NDArray[np.integer]) -> F32:
    """Inverse class frequency, 1.0 each for balanced labels."""
    counts = np.bincount(np.asarray(labels, dtype=np.int64), minlength=2)[:2].astype(np.float64)
    weights = np.where(counts > 0, counts.sum() / (2.0 * np.maximum(counts, 1.0)), 1.0)
    return weights.astype(np.float32)


def augment(windows: F32, rng: np.random.Generator) -> F32:
    """Each window through one channel map drawn uniformly from AUGMENT_MAPS."""
    maps = AUGMENT_MAPS[rng.integers(0, len(AUGMENT_MAPS), windows.shape[0])]
    out: F32 = np.take_along_axis(windows, maps[:, None, :], axis=2)
    return out


def _source(split: SplitWindows) -> npt.NDArray[Any] | SplitWindows:
    """The split's windows in memory when they fit the budget, else read batch by batch."""
    if split.nbytes <= IN_MEMORY_BYTES:
        return split.windows(slice(None))
    return split


class _Model:
    """The jitted training step (loss, gradients, Adam) of one network shape and normalisation."""

    def __init__(self, shape: TcnShape, norm: Normalisation, learning_rate: float) -> None:
        self.shape = shape
        self.centre = norm.centre
        self.mean = jnp.asarray(norm.mean.reshape(1, 1, -1))
        self.inv_std = jnp.asarray(1.0 / norm.std.reshape(1, 1, -1))
        self.optimiser = optax.adam(learning_rate)
        self.step = jax.jit(self._step)

    def _loss(self, params: Params, x: jax.Array, y: jax.Array, w: jax.Array) -> tuple[jax.Array, jax.Array]:
        if self.centre:  # as Normalisation.apply
            x = x - jnp.mean(x, axis=1, keepdims=True)
        out = logits(params, self.shape, (x - self.mean) * self.inv_std)
        nll = -jnp.take_along_axis(jax.nn.log_softmax(out), y[:, None], axis=1)[:, 0]
        return jnp.sum(nll * w[y]) / jnp.sum(w[y]), jnp.sum(jnp.argmax(out, axis=1) == y)

    def _step(
        self, params: Params, state: Any, x: jax.Array, y: jax.Array, w: jax.Array
    ) -> tuple[Params, Any, jax.Array, jax.Array]:
        (loss, correct), grads = jax.value_and_grad(self._loss, has_aux=True)(params, x, y, w)
        updates, state = self.optimiser.update(grads, state, params)
        return optax.apply_updates(params, updates), state, loss, correct


def evaluate(
    weights: Weights,
    shape: TcnShape,
    source: npt.NDArray[Any] | SplitWindows,
    labels: npt.NDArray[np.int32],
    *,
    norm: Normalisation,
    w: F32,
) -> tuple[float, float]:
    """(class-weighted mean loss, accuracy) over a whole split, by the NumPy inference the saved
    model will run with (no second compilation, and early stopping judges the deployed code)."""
    loss = weight = correct = 0.0
    for start in range(0, labels.shape[0], EVAL_BATCH):
        x = norm.apply(np.asarray(source[start : start + EVAL_BATCH], np.float32))
        y = labels[start : start + EVAL_BATCH]
        out = tcn.logits(weights, shape, x).astype(np.float64)
        shifted = out - out.max(axis=1, keepdims=True)
        nll = np.log(np.exp(shifted).sum(axis=1)) - shifted[np.arange(y.size), y]
        loss += float(np.sum(nll * w[y]))
        weight += float(np.sum(w[y]))
        correct += float(np.sum(np.argmax(out, axis=1) == y))
    return loss / max(weight, 1e-12), correct / max(labels.shape[0], 1)


def train_tcn(
    data: TrainingData, output: Path, config: TrainConfig, progress: EpochHook | None
) -> dict[str, Any]:
    """Train, early-stop on val, save the best epoch's weights to `output`; returns the card."""
    started = time.perf_counter()
    dataset, train, val = data.dataset, data.train, data.val
    rng = np.random.default_rng(config.seed)
    shape = TcnShape(window=train.window)
    norm = input_normalisation(train, centre=config.centre)
    model = _Model(shape, norm, config.learning_rate)
    init = init_weights(shape, rng)
    params: Params = {k: jnp.asarray(v) for k, v in init.items()}
    state = model.optimiser.init(params)
    train_x, val_x = _source(train), _source(val)
    train_y = np.asarray(train.labels, np.int32)
    val_y = np.asarray(val.labels, np.int32)
    w_train, w_val = jnp.asarray(class_weights(train_y)), class_weights(val_y)
    batch = min(config.batch_size, len(train))
    steps = len(train) // batch  # the last partial batch is dropped: one compiled shape
    curves: dict[str, list[float]] = {
        "train_loss": [],
        "train_accuracy": [],
        "val_loss": [],
        "val_accuracy": [],
    }
    best_loss, best_epoch, best = float("inf"), 0, init
    if progress is not None:
        progress.on_start(len(train), len(val))
    for epoch in range(1, config.epochs + 1):
        epoch_started = time.perf_counter()
        order = rng.permutation(len(train))
        loss_sum = correct_sum = 0.0
        for k in range(steps):
            idx = np.sort(order[k * batch : (k + 1) * batch])
            x = np.asarray(train_x[idx], np.float32)
            if config.augment:
                x = augment(x, rng)
            params, state, loss, correct = model.step(
                params, state, jnp.asarray(x), jnp.asarray(train_y[idx]), w_train
            )
            loss_sum += float(loss) * batch
            correct_sum += float(correct)
        weights = {k: np.asarray(v, dtype=np.float32) for k, v in params.items()}
        val_loss, val_accuracy = evaluate(weights, shape, val_x, val_y, norm=norm, w=w_val)
        curves["train_loss"].append(round(loss_sum / (steps * batch), 6))
        curves["train_accuracy"].append(round(correct_sum / (steps * batch), 6))
        curves["val_loss"].append(round(val_loss, 6))
        curves["val_accuracy"].append(round(val_accuracy, 6))
        if val_loss < best_loss:
            best_loss, best_epoch, best = val_loss, epoch, weights
        if progress is not None:
            progress.on_epoch(
                EpochStats(
                    epoch=epoch,
                    epochs=config.epochs,
                    train_loss=curves["train_loss"][-1],
                    train_accuracy=curves["train_accuracy"][-1],
                    val_loss=val_loss,
                    val_accuracy=val_accuracy,
                    best_epoch=best_epoch,
                    seconds=time.perf_counter() - epoch_started,
                )
            )
        if epoch - best_epoch >= config.patience:
            break
    if best_epoch == 0:
        raise TrainingError(f"{dataset}: the validation loss was never finite; no model written")
    card: dict[str, Any] = {
        "detector": KIND,
        "dataset": str(dataset),
        "dataset_sha256": dataset_sha256(dataset),
        "seed": config.seed,
        "epochs": config.epochs,
        "epochs_run": len(curves["val_loss"]),
        "best_epoch": best_epoch,
        "best_val_loss": round(best_loss, 6),
        "best_val_accuracy": curves["val_accuracy"][best_epoch - 1],
        "patience": config.patience,
        "batch_size": batch,
        "learning_rate": config.learning_rate,
        "optimiser": "adam",
        "augmentation": list(AUGMENTATIONS) if config.augment else [],
        "centre_windows": config.centre,
        "class_weights": [float(v) for v in class_weights(train_y)],
        "train_windows": len(train),
        "val_windows": len(val),
        "parameters": parameter_count(shape),
        "curves": curves,
        "wall_s": round(time.perf_counter() - started, 3),
        "framework": {"jax": jax.__version__, "optax": optax.__version__},
    }
    save_model(
        output,
        kind=KIND,
        window=shape.window,
        channels=range(N_CHANNELS),
        arrays={**best, "input.mean": norm.mean, "input.std": norm.std},
        normalisation=norm.to_meta(),
        card=card,
        extra={"architecture": shape.to_dict()},
    )
    return card
