"""The NumPy TCN: its size, its causal convolution against the definition, agreement with the JAX
forward pass used in training, and its model file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from detectors.errors import ModelFileError
from detectors.modelfile import save_model
from detectors.registry import load_detector
from detectors.tcn import (
    TcnDetector,
    TcnShape,
    Weights,
    _causal_conv,
    init_weights,
    logits,
    parameter_count,
    slip_probability,
    weight_shapes,
)


def _random_weights(shape: TcnShape, seed: int) -> Weights:
    """Initial weights with every bias, layer-norm scale and offset randomised too."""
    rng = np.random.default_rng(seed)
    weights = init_weights(shape, rng)
    for name, value in weights.items():
        if not name.endswith(".weight"):
            base = 1.0 if name.endswith(".scale") else 0.0
            weights[name] = (base + 0.3 * rng.standard_normal(value.shape)).astype(np.float32)
    return weights


def _save(
    path: Path, shape: TcnShape, weights: Weights, mean: np.ndarray, std: np.ndarray, *, centre: str = "none"
) -> Path:
    save_model(
        path,
        kind="tcn",
        window=shape.window,
        channels=range(6),
        arrays={**weights, "input.mean": mean.astype(np.float32), "input.std": std.astype(np.float32)},
        normalisation={"mean": mean.tolist(), "std": std.tolist(), "centre": centre},
        card={},
        extra={"architecture": shape.to_dict()},
    )
    return path


def test_the_network_has_about_ten_thousand_parameters_and_sees_the_window() -> None:
    shape = TcnShape()
    count = parameter_count(shape)
    print(f"TCN parameters: {count}, receptive field {shape.receptive_field} samples")
    assert 9_000 <= count <= 11_000
    assert count == sum(v.size for v in init_weights(shape, np.random.default_rng(0)).values())
    assert shape.receptive_field >= shape.window
    convs = [n for n in weight_shapes(shape) if ".conv" in n and n.endswith(".weight")]
    assert len(convs) == 8 and [n for n in weight_shapes(shape) if "residual" in n] == [
        "block0.residual.weight",
        "block0.residual.bias",
    ]


def test_the_causal_convolution_is_its_definition() -> None:
    rng = np.random.default_rng(1)
    x = rng.standard_normal((2, 30, 3)).astype(np.float32)
    w = rng.standard_normal((4, 3, 5)).astype(np.float32)
    b = rng.standard_normal(5).astype(np.float32)
    for d in (1, 2, 4, 8):
        expected = np.zeros((2, 30, 5))
        for t in range(30):
            expected[:, t] = b
            for j in range(4):
                s = t - (4 - 1 - j) * d
                if s >= 0:
                    expected[:, t] += x[:, s] @ w[j]
        np.testing.assert_allclose(_causal_conv(x, w, b, d), expected, rtol=1e-5, atol=1e-5)


def test_the_first_sample_still_counts_and_the_batch_does_not() -> None:
    shape = TcnShape()
    weights = _random_weights(shape, 2)
    x = np.random.default_rng(3).standard_normal((5, 100, 6)).astype(np.float32)
    moved = x.copy()
    moved[:, 0] += 3.0
    assert np.all(np.abs(logits(weights, shape, moved) - logits(weights, shape, x)) > 1e-6)
    one_by_one = np.concatenate([logits(weights, shape, x[i : i + 1]) for i in range(5)])
    np.testing.assert_allclose(logits(weights, shape, x), one_by_one, rtol=1e-5, atol=1e-6)


def test_numpy_and_jax_forward_passes_agree() -> None:
    pytest.importorskip("jax")
    import jax
    import jax.numpy as jnp

    from detectors import tcn_jax

    forward = jax.jit(tcn_jax.logits, static_argnums=1)  # one compilation, not one per operation
    shape = TcnShape()
    weights = _random_weights(shape, 4)
    x = np.random.default_rng(4).standard_normal((16, shape.window, 6)).astype(np.float32)
    ours = logits(weights, shape, x)
    theirs = np.asarray(forward({k: jnp.asarray(v) for k, v in weights.items()}, shape, jnp.asarray(x)))
    scale = max(1.0, float(np.abs(ours).max()))
    assert scale > 0.5  # random weights give logits far from zero: the comparison means something
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-5 * scale)


def test_the_detector_normalises_and_answers_the_softmax(tmp_path: Path) -> None:
    shape = TcnShape()
    weights = _random_weights(shape, 6)
    mean, std = np.linspace(-300, -100, 6), np.linspace(5, 30, 6)
    path = _save(tmp_path / "tcn.npz", shape, weights, mean, std)
    detector = load_detector("tcn", path, window=100)
    assert isinstance(detector, TcnDetector)
    assert detector.identity.details["parameters"] == str(parameter_count(shape))
    raw = (mean + std * np.random.default_rng(7).standard_normal((3, 100, 6))).astype(np.float32)
    expected = slip_probability(logits(weights, shape, ((raw - mean) / std).astype(np.float32)))
    got = detector.predict(raw)
    assert got.dtype == np.float32 and got.shape == (3,)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    exp = np.exp(logits(weights, shape, ((raw - mean) / std).astype(np.float32)).astype(np.float64))
    np.testing.assert_allclose(got, exp[:, 1] / exp.sum(axis=1), rtol=1e-5)
    with pytest.raises(ValueError, match=r"expected windows \(B, 100, 6\)"):
        detector.predict(raw[:, :50])
    centred = load_detector("tcn", _save(tmp_path / "c.npz", shape, weights, mean * 0, std, centre="window"))
    own_mean = raw - raw.mean(axis=1, keepdims=True)
    expected = slip_probability(logits(weights, shape, (own_mean / std).astype(np.float32)))
    np.testing.assert_allclose(centred.predict(raw), expected, rtol=1e-5, atol=1e-6)


def test_a_tcn_model_with_a_wrong_array_or_normalisation_is_refused(tmp_path: Path) -> None:
    shape = TcnShape()
    weights = _random_weights(shape, 8)
    weights["fc2.weight"] = weights["fc2.weight"][:, :1]
    path = _save(tmp_path / "bad.npz", shape, weights, np.zeros(6), np.ones(6))
    with pytest.raises(ModelFileError, match=r"'fc2.weight' has shape \(32, 1\), expected \(32, 2\)"):
        load_detector("tcn", path)
    path = _save(tmp_path / "std.npz", shape, _random_weights(shape, 8), np.zeros(6), np.zeros(6))
    with pytest.raises(ModelFileError, match="stds > 0"):
        load_detector("tcn", path)
    path = _save(
        tmp_path / "c.npz", shape, _random_weights(shape, 8), np.zeros(6), np.ones(6), centre="trial"
    )
    with pytest.raises(ModelFileError, match="unknown input centring 'trial'"):
        load_detector("tcn", path)
