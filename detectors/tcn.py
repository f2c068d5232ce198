"""`tcn`: the thesis's temporal convolutional network, inference in plain NumPy.

Architecture (`TcnShape`): four residual blocks with dilations 1, 2, 4, 8; each block is two
causal dilated 1-D convolutions of `kernel` taps, each followed by layer normalisation (over the
channels at every time step) and ReLU; the block adds its input (through a 1x1 convolution when
the channel count changes) and applies ReLU. The last time step's features then pass two fully
connected layers (ReLU between) and a softmax over {no slip, slip}. With kernel 5 the receptive
field is 1 + 2 * 4 * (1 + 2 + 4 + 8) = 121 samples, the whole 100-sample window.

Causal convolution convention (shared with the JAX training code, `detectors.tcn_jax`):
y[t] = b + sum_j x[t - (kernel - 1 - j) * d] @ w[j], with x = 0 before the window, w of shape
(kernel, in, out). NumPy computes it as one matmul over `kernel` shifted copies of the input.
Inputs are normalised per channel (`Normalisation`): optionally each window's own per-channel mean
is removed first (the load level follows the normal force, not slip), then the training split's
per-channel mean is subtracted and its standard deviation divided out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from detectors.base import F32, N_CHANNELS, DetectorIdentity, DetectorInput
from detectors.errors import ModelFileError
from detectors.modelfile import FromModelFile, ModelFile

KIND = "tcn"
Weights = dict[str, npt.NDArray[np.float32]]
Conv = Callable[[F32, F32, F32, int], F32]  # (x, w, b, dilation) -> y
LAYER_NORM_EPS = 1e-5
INFERENCE_CHUNK = 256  # windows per forward pass: bounded memory (~8 MB of taps) for any batch


@dataclass(frozen=True, kw_only=True)
class TcnShape:
    """The network's sizes (saved in the model file's `meta["architecture"]`)."""

    window: int = 100
    channels: int = N_CHANNELS
    hidden: int = 16
    kernel: int = 5
    dilations: tuple[int, ...] = (1, 2, 4, 8)
    fc_hidden: int = 32
    classes: int = 2

    @property
    def receptive_field(self) -> int:
        return 1 + 2 * (self.kernel - 1) * sum(self.dilations)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TcnShape:
        return cls(**{**data, "dilations": tuple(data["dilations"])})


@dataclass(frozen=True)
class Normalisation:
    """The model's input normalisation: ((x - window mean if centre) - mean) / std, per channel."""

    mean: F32  # (channels,) over the (centred) training windows
    std: F32  # (channels,) > 0
    centre: bool  # remove each window's per-channel mean first

    def apply(self, x: F32) -> F32:
        if self.centre:
            x = x - x.mean(axis=1, keepdims=True)
        out: F32 = (x - self.mean.reshape(1, 1, -1)) * (1.0 / self.std).reshape(1, 1, -1)
        return out.astype(np.float32, copy=False)

    def to_meta(self) -> dict[str, Any]:
        return {
            "centre": "window" if self.centre else "none",
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "from": "train split, per channel",
        }


def weight_shapes(shape: TcnShape) -> dict[str, tuple[int, ...]]:
    """Every array of the network by name (the model file's layout)."""
    out: dict[str, tuple[int, ...]] = {}
    cin = shape.channels
    for i, _ in enumerate(shape.dilations):
        for j, n_in in enumerate((cin, shape.hidden)):
            out[f"block{i}.conv{j}.weight"] = (shape.kernel, n_in, shape.hidden)
            out[f"block{i}.conv{j}.bias"] = (shape.hidden,)
            out[f"block{i}.norm{j}.scale"] = (shape.hidden,)
            out[f"block{i}.norm{j}.offset"] = (shape.hidden,)
        if cin != shape.hidden:
            out[f"block{i}.residual.weight"] = (cin, shape.hidden)
            out[f"block{i}.residual.bias"] = (shape.hidden,)
        cin = shape.hidden
    out["fc1.weight"] = (shape.hidden, shape.fc_hidden)
    out["fc1.bias"] = (shape.fc_hidden,)
    out["fc2.weight"] = (shape.fc_hidden, shape.classes)
    out["fc2.bias"] = (shape.classes,)
    return out


def parameter_count(shape: TcnShape) -> int:
    return sum(int(np.prod(s)) for s in weight_shapes(shape).values())


def init_weights(shape: TcnShape, rng: np.random.Generator) -> Weights:
    """He-normal weights, zero biases, unit layer-norm scales."""
    out: Weights = {}
    for name, dims in weight_shapes(shape).items():
        if name.endswith(".weight"):
            fan_in = int(np.prod(dims[:-1]))
            out[name] = (rng.standard_normal(dims) * np.sqrt(2.0 / fan_in)).astype(np.float32)
        elif name.endswith(".scale"):
            out[name] = np.ones(dims, np.float32)
        else:
            out[name] = np.zeros(dims, np.float32)
    return out


def _causal_conv(x: F32, w: F32, b: F32, dilation: int) -> F32:
    """(B, T, in) -> (B, T, out): the `kernel` shifted copies side by side, one matmul."""
    batch, steps, n_in = x.shape
    kernel = w.shape[0]
    pad = (kernel - 1) * dilation
    padded = np.zeros((batch, steps + pad, n_in), dtype=x.dtype)
    padded[:, pad:] = x
    taps = np.concatenate([padded[:, j * dilation : j * dilation + steps] for j in range(kernel)], axis=2)
    out: F32 = taps @ w.reshape(kernel * n_in, -1) + b
    return out


def _layer_norm_relu(x: F32, scale: F32, offset: F32) -> F32:
    """ReLU(layer norm over the channels), in place on one centred copy (half the passes)."""
    centred = x - x.mean(axis=-1, keepdims=True)
    std = np.einsum("...c,...c->...", centred, centred)[..., None]
    std *= 1.0 / centred.shape[-1]
    std += LAYER_NORM_EPS
    np.sqrt(std, out=std)
    centred /= std
    centred *= scale
    centred += offset
    out: F32 = np.maximum(centred, 0.0, out=centred)
    return out


def logits(weights: Weights, shape: TcnShape, x: F32, conv: Conv | None = None) -> F32:
    """Normalised windows (B, T, channels) -> class logits (B, classes); `conv` replaces the causal
    convolution (the benchmark's baseline computes it by its definition)."""
    conv = conv or _causal_conv
    h = x
    for i, d in enumerate(shape.dilations):
        y = h
        for j in range(2):
            y = conv(y, weights[f"block{i}.conv{j}.weight"], weights[f"block{i}.conv{j}.bias"], d)
            y = _layer_norm_relu(y, weights[f"block{i}.norm{j}.scale"], weights[f"block{i}.norm{j}.offset"])
        residual = h
        if f"block{i}.residual.weight" in weights:
            residual = h @ weights[f"block{i}.residual.weight"] + weights[f"block{i}.residual.bias"]
        y += residual
        h = np.maximum(y, 0.0, out=y)
    last = h[:, -1, :]
    hidden = np.maximum(last @ weights["fc1.weight"] + weights["fc1.bias"], 0.0)
    out: F32 = hidden @ weights["fc2.weight"] + weights["fc2.bias"]
    return out


def slip_probability(logit: F32) -> F32:
    """Softmax over the classes, the slip class's share (numerically stable)."""
    shifted = logit - logit.max(axis=1, keepdims=True)
    e = np.exp(shifted)
    out: F32 = (e[:, 1] / e.sum(axis=1)).astype(np.float32)
    return out


class TcnDetector(FromModelFile):
    """The TCN of a model file (`slipkit train`), run in NumPy."""

    KIND = KIND

    def __init__(self, model: ModelFile) -> None:
        try:
            self.shape = TcnShape.from_dict(dict(model.meta["architecture"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{model.path}: the TCN model has no valid architecture ({exc})") from None
        if self.shape.window != model.window or self.shape.channels != len(model.channels):
            raise ModelFileError(
                f"{model.path}: the architecture disagrees with the model's window or channels"
            )
        self.weights: Weights = {}
        for name, dims in weight_shapes(self.shape).items():
            array = model.array(name)
            if array.shape != dims:
                raise ModelFileError(f"{model.path}: array {name!r} has shape {array.shape}, expected {dims}")
            self.weights[name] = np.ascontiguousarray(array, dtype=np.float32)
        mean = np.asarray(model.array("input.mean"), np.float32)
        std = np.asarray(model.array("input.std"), np.float32)
        n = self.shape.channels
        if mean.shape != (n,) or std.shape != (n,) or not np.all(std > 0):
            raise ModelFileError(f"{model.path}: the input normalisation needs {n} means and {n} stds > 0")
        centre = model.meta["normalisation"].get("centre", "none")
        if centre not in ("window", "none"):
            raise ModelFileError(f"{model.path}: unknown input centring {centre!r} (window or none)")
        self.normalisation = Normalisation(mean=mean, std=std, centre=centre == "window")
        self._input = DetectorInput(window=model.window, channels=model.channels)
        self._identity = DetectorIdentity(
            name=KIND,
            model_path=str(model.path),
            model_sha256=model.sha256,
            details={
                "parameters": str(parameter_count(self.shape)),
                "receptive_field": str(self.shape.receptive_field),
            },
        )

    def predict(self, windows: F32) -> F32:
        x = np.asarray(windows, dtype=np.float32)
        if x.ndim != 3 or x.shape[1:] != (self.shape.window, self.shape.channels):
            raise ValueError(
                f"expected windows (B, {self.shape.window}, {self.shape.channels}), got {x.shape}"
            )
        if x.shape[0] <= INFERENCE_CHUNK:  # a live batch of one: no slicing, no concatenation
            return self._probability(x)
        return np.concatenate(
            [self._probability(x[s : s + INFERENCE_CHUNK]) for s in range(0, x.shape[0], INFERENCE_CHUNK)]
        )

    def _probability(self, x: F32) -> F32:
        return slip_probability(logits(self.weights, self.shape, self.normalisation.apply(x)))
