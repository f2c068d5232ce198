"""Benchmark: the shipped detectors' inference time per window on this CPU.

Writes a TCN model file (initial weights: the time does not depend on their values) and a PSD
model file, loads them as every caller does (`load_detector`; for the TCN `TcnDetector.load`, the
call it makes), and times `predict` on batches of 1 (a live detector's case: p50 and p99 per
call) and 256 (offline evaluation: per-window time amortised over the batch, median of repeats).
The baseline is the
TCN's network with its causal convolutions computed by their definition (one matmul per time
step and tap) against the shipped shifted-copies matmul, same weights, same run.

    python -m bench.detect_inference [--calls 2000] [--repeats 20] [--baseline-calls 50]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench._report import median_time, percentile, report
from detectors import tcn
from detectors.base import Detector
from detectors.modelfile import save_model
from detectors.registry import load_detector
from detectors.tcn import TcnShape, init_weights

BATCH = 256


def _write_models(folder: Path, shape: TcnShape) -> tuple[Path, Path]:
    weights = init_weights(shape, np.random.default_rng(0))
    tcn_path, psd_path = folder / "tcn.npz", folder / "psd.npz"
    save_model(
        tcn_path,
        kind="tcn",
        window=shape.window,
        channels=range(6),
        arrays={**weights, "input.mean": np.zeros(6, np.float32), "input.std": np.full(6, 20.0, np.float32)},
        normalisation={},
        card={},
        extra={"architecture": shape.to_dict()},
    )
    save_model(
        psd_path,
        kind="psd",
        window=shape.window,
        channels=range(6),
        arrays={
            "threshold": np.float64(10.0),
            "band_hz": np.array([10.0, 50.0]),
            "segment": np.int64(50),
            "rate_hz": np.float64(100.0),
        },
        normalisation={},
        card={},
    )
    return tcn_path, psd_path


def _per_call(detector: Detector, window: np.ndarray, calls: int) -> tuple[list[float], list[float]]:
    """Wall and thread-CPU seconds of each call: on a shared machine the wall p99 is mostly the
    time the process waited for a core, the CPU p99 what the call itself costs."""
    predict = detector.predict
    for _ in range(min(50, calls)):
        predict(window)
    wall, cpu = [], []
    for _ in range(calls):
        start, start_cpu = time.perf_counter(), time.thread_time()
        predict(window)
        cpu.append(time.thread_time() - start_cpu)
        wall.append(time.perf_counter() - start)
    return wall, cpu


def _definition_conv(x: np.ndarray, w: np.ndarray, b: np.ndarray, dilation: int) -> np.ndarray:
    """y[t] = b + sum_j x[t - (k-1-j) d] @ w[j], one matmul per time step and tap."""
    kernel = w.shape[0]
    out = np.empty((x.shape[0], x.shape[1], w.shape[2]), dtype=np.float32)
    for t in range(x.shape[1]):
        acc = np.broadcast_to(b, (x.shape[0], w.shape[2])).copy()
        for j in range(kernel):
            s = t - (kernel - 1 - j) * dilation
            if s >= 0:
                acc += x[:, s] @ w[j]
        out[:, t] = acc
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000, help="batch-1 calls timed per detector")
    parser.add_argument("--repeats", type=int, default=20, help="timed batches of 256")
    parser.add_argument("--baseline-calls", type=int, default=50, help="batch-1 calls of the baseline")
    args = parser.parse_args()
    shape = TcnShape()
    rng = np.random.default_rng(1)
    one = rng.normal(-200.0, 20.0, (1, shape.window, 6)).astype(np.float32)
    batch = rng.normal(-200.0, 20.0, (BATCH, shape.window, 6)).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        tcn_path, psd_path = _write_models(Path(tmp), shape)
        tcn_detector = tcn.TcnDetector.load(tcn_path, window=shape.window)
        psd_detector = load_detector("psd", psd_path, window=shape.window)
    tcn_times, tcn_cpu = _per_call(tcn_detector, one, args.calls)
    psd_times, psd_cpu = _per_call(psd_detector, one, args.calls)
    tcn_batch = median_time(lambda: tcn_detector.predict(batch), args.repeats) / BATCH
    psd_batch = median_time(lambda: psd_detector.predict(batch), args.repeats) / BATCH

    # Baseline: the network itself (no normalisation, no softmax) with either convolution.
    weights = tcn_detector.weights
    fast = [median_time(lambda: tcn.logits(weights, shape, one), 1) for _ in range(args.baseline_calls * 4)]
    slow = [
        median_time(lambda: tcn.logits(weights, shape, one, conv=_definition_conv), 1)
        for _ in range(args.baseline_calls)
    ]
    ms = 1e3
    report(
        "detect_inference",
        {
            "tcn_parameters": tcn.parameter_count(shape),
            "load_average_1min": round(os.getloadavg()[0], 2),  # p99 on a shared machine is its queue
            "tcn_batch1_p50_ms": percentile(tcn_times, 50) * ms,
            "tcn_batch1_p99_ms": percentile(tcn_times, 99) * ms,
            "tcn_batch1_cpu_p99_ms": percentile(tcn_cpu, 99) * ms,
            f"tcn_batch{BATCH}_per_window_ms": tcn_batch * ms,
            "psd_batch1_p50_ms": percentile(psd_times, 50) * ms,
            "psd_batch1_p99_ms": percentile(psd_times, 99) * ms,
            "psd_batch1_cpu_p99_ms": percentile(psd_cpu, 99) * ms,
            f"psd_batch{BATCH}_per_window_ms": psd_batch * ms,
            "tcn_network_batch1_p50_ms": percentile(fast, 50) * ms,
            "baseline_network_by_definition_batch1_p50_ms": percentile(slow, 50) * ms,
        },
        ratio=(
            "TCN network batch-1 p50, definition / vectorised",
            percentile(slow, 50) / percentile(fast, 50),
        ),
        targets={"tcn_batch1_p99_ms": "<= 2 ms"},
    )


if __name__ == "__main__":
    main()
