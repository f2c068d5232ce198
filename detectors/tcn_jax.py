"""The TCN's forward pass in JAX, for training (imported only by `detectors.train_tcn`).

The same network and weight layout as `detectors.tcn` (its docstring fixes the convolution
convention), computed independently with XLA's dilated convolution rather than NumPy's shifted
copies, so the test that compares the two checks the layout, not one implementation against itself.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from detectors.tcn import LAYER_NORM_EPS, TcnShape

Params = dict[str, Any]  # name -> jax.Array, the layout of `detectors.tcn.weight_shapes`


def _causal_conv(x: jax.Array, w: jax.Array, b: jax.Array, dilation: int) -> jax.Array:
    pad = (w.shape[0] - 1) * dilation
    y = jax.lax.conv_general_dilated(
        x,
        w,
        window_strides=(1,),
        padding=[(pad, 0)],
        rhs_dilation=(dilation,),
        dimension_numbers=("NWC", "WIO", "NWC"),
        precision=jax.lax.Precision.HIGHEST,
    )
    return y + b


def _layer_norm_relu(x: jax.Array, scale: jax.Array, offset: jax.Array) -> jax.Array:
    mean = jnp.mean(x, axis=-1, keepdims=True)
    var = jnp.var(x, axis=-1, keepdims=True)
    return jax.nn.relu((x - mean) * jax.lax.rsqrt(var + LAYER_NORM_EPS) * scale + offset)


def logits(params: Params, shape: TcnShape, x: jax.Array) -> jax.Array:
    """Normalised windows (B, T, channels) -> class logits (B, classes)."""
    dot = jax.lax.Precision.HIGHEST
    h = x
    for i, d in enumerate(shape.dilations):
        y = h
        for j in range(2):
            y = _causal_conv(y, params[f"block{i}.conv{j}.weight"], params[f"block{i}.conv{j}.bias"], d)
            y = _layer_norm_relu(y, params[f"block{i}.norm{j}.scale"], params[f"block{i}.norm{j}.offset"])
        residual = h
        if f"block{i}.residual.weight" in params:
            residual = jnp.matmul(h, params[f"block{i}.residual.weight"], precision=dot)
            residual = residual + params[f"block{i}.residual.bias"]
        h = jax.nn.relu(y + residual)
    hidden = jax.nn.relu(jnp.matmul(h[:, -1, :], params["fc1.weight"], precision=dot) + params["fc1.bias"])
    out: jax.Array = jnp.matmul(hidden, params["fc2.weight"], precision=dot) + params["fc2.bias"]
    return out
