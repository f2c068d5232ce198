"""Fixtures of the detector tests: datasets made by the real export, and hand-made window sets.

`vibration_dataset` exports synthetic trials (`sim.synthetic_phases`) whose barometers ring while
the fingertip slides or turns (band-limited 12-45 Hz vibration added to the zeroed counts of the
slipping rows, as stick-slip does on the rig), through `labeller.pipeline.export_dataset`; the
labels are the labeller's own, from the velocities. `write_windows_dataset` writes a dataset's
NumPy layout directly from arrays, for tests that need exact control of the windows.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from scipy import signal

from labeller.config import ExportConfig, Format, WindowConfig
from labeller.pipeline import export_dataset
from sim.synthetic import Fields
from sim.synthetic_phases import TrialSpec, rotate, slide, static, write_trial

RATE_HZ = 100.0


def vibration(n: int, rng: np.random.Generator, amplitude: float) -> npt.NDArray[np.float64]:
    """(n, 6) band-limited (12-45 Hz at 100 Hz) noise of about `amplitude` counts rms per channel."""
    sos = signal.butter(4, (12.0, 45.0), btype="bandpass", fs=RATE_HZ, output="sos")
    raw = signal.sosfilt(sos, rng.standard_normal((n + 200, 6)), axis=0)[200:]
    out: npt.NDArray[np.float64] = raw / raw.std(axis=0) * amplitude
    return out


def _ringing(seed: int, amplitude: float) -> Callable[[Fields], None]:
    def edit(fields: Fields) -> None:
        speed = np.asarray(fields["tcp_speed"], dtype=np.float64)
        slipping = (np.hypot(speed[:, 0], speed[:, 1]) > 1e-6) | (np.abs(speed[:, 5]) > 1e-6)
        counts = np.asarray(fields["pressure_zeroed_counts"], dtype=np.float64)
        ring = vibration(counts.shape[0], np.random.default_rng(1000 + seed), amplitude)
        fields["pressure_zeroed_counts"] = counts + np.round(ring * slipping[:, None])

    return edit


def ringing_specs(count: int) -> list[TrialSpec]:
    """`count` trials: static, a slide, static, a turn, static; vibration while slipping."""
    specs = []
    for i in range(count):
        specs.append(
            TrialSpec(
                trial_id=f"ring_{i}",
                phases=[
                    static(180, force_n=4.0 + 0.5 * (i % 3)),
                    slide(220, 0.02 + 0.01 * (i % 4), 40.0 * i, stroke=0),
                    static(160),
                    rotate(180, 0.8 if i % 2 else -0.8, stroke=1),
                    static(160),
                ],
                seed=i,
                edit=_ringing(i, amplitude=3.0 + 0.5 * (i % 3)),
            )
        )
    return specs


@pytest.fixture(scope="session")
def vibration_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset exported from 10 ringing trials (train / val / test by trial); read-only!"""
    trials = tmp_path_factory.mktemp("ringing_trials")
    for spec in ringing_specs(10):
        write_trial(trials, spec)
    out = tmp_path_factory.mktemp("ringing_dataset") / "ds"
    export_dataset([trials], out, ExportConfig(formats=(Format.NPY,), seed=0))
    return out


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small export of 5 ringing trials in windows of 50 samples (3 / 1 / 1 trials); read-only!"""
    trials = tmp_path_factory.mktemp("small_trials")
    for spec in ringing_specs(5):
        write_trial(trials, spec)
    out = tmp_path_factory.mktemp("small_dataset") / "ds"
    config = ExportConfig(
        formats=(Format.NPY,), window=WindowConfig(length=50), split=(0.6, 0.2, 0.2), seed=1
    )
    export_dataset([trials], out, config)
    return out


def write_windows_dataset(
    root: Path, splits: Mapping[str, tuple[npt.NDArray[np.float32], npt.NDArray[np.int8]]]
) -> Path:
    """A dataset directory in the export's materialised NumPy layout (`--npy-layout windows`) with
    the given (windows, labels) per split, each window a trial of its own."""
    for split, (windows, labels) in splits.items():
        folder = root / "npy" / split
        folder.mkdir(parents=True)
        n = len(labels)
        np.save(folder / "pressure_counts.npy", windows.astype(np.float32))
        np.save(folder / "labels.npy", labels.astype(np.int8))
        np.save(folder / "slip.npy", np.zeros((n, 3), dtype=np.float32))
        np.save(folder / "slip_type.npy", labels.astype(np.int8))
        np.save(folder / "trial_index.npy", np.zeros(n, dtype=np.int32))
        np.save(folder / "end_row.npy", np.full(n, windows.shape[1] - 1, dtype=np.int32))
    (root / "npy" / "trials.json").write_text(json.dumps(["synthetic"]), encoding="utf-8")
    (root / "card.json").write_text(json.dumps({"frame_rate_hz": RATE_HZ}), encoding="utf-8")
    return root


def synthetic_windows(
    n: int, rng: np.random.Generator, window: int = 100
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int8]]:
    """Half quiet windows, half with high-frequency vibration (label 1); every window has a load
    level, a slow sway of up to 40 counts and 1-count sensor noise, so only the high band tells."""
    labels = (np.arange(n) % 2).astype(np.int8)
    t = np.arange(window) / RATE_HZ
    level = rng.uniform(-400.0, -50.0, (n, 1, 6))
    sway = rng.uniform(0.0, 40.0, (n, 1, 1)) * np.sin(
        2 * np.pi * rng.uniform(0.2, 1.0, (n, 1, 1)) * t[None, :, None] + rng.uniform(0, 6.3, (n, 1, 1))
    )
    noise = rng.normal(0.0, 1.0, (n, window, 6))
    ring = np.stack([vibration(window, rng, rng.uniform(2.0, 5.0)) for _ in range(n)])
    windows = np.round(level + sway + noise + ring * labels[:, None, None])
    return windows.astype(np.float32), labels


# -- the evaluation's trials and datasets ------------------------------------------------------
#: Rows where each synthetic trial's slip phases start: the ground truth of its transitions.
SLIDE_START, ROTATE_START = 200, 600
PERIOD_NS = 10_000_000


def eval_specs() -> list[TrialSpec]:
    """Four trials (two surfaces): press, slide, press, turn, press; known phase boundaries."""
    surfaces = [("planar", None), ("sphere", None)]
    return [
        TrialSpec(
            trial_id=f"eval_{i}",
            phases=[
                static(SLIDE_START),
                slide(250, 0.05, 90.0 * (i % 2) + 45.0 * (i // 2), stroke=0),
                static(ROTATE_START - SLIDE_START - 250),
                rotate(200, 1.0, stroke=1),
                static(150),
            ],
            surface=surfaces[i % 2][0],
            surface_axis=surfaces[i % 2][1],
            seed=i,
        )
        for i in range(4)
    ]


@pytest.fixture(scope="session")
def eval_trials(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The trial files (read-only!)."""
    folder = tmp_path_factory.mktemp("eval_trials")
    for spec in eval_specs():
        write_trial(folder, spec)
    return folder


@pytest.fixture(scope="session")
def eval_dataset(eval_trials: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset of those trials with two test trials (read-only!)."""
    out = tmp_path_factory.mktemp("eval_ds") / "ds"
    export_dataset([eval_trials], out, ExportConfig(split=(0.5, 0.0, 0.5)))
    return out


@pytest.fixture(scope="session")
def no_test_dataset(eval_trials: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset of those trials without a test split."""
    out = tmp_path_factory.mktemp("eval_ds_notest") / "ds"
    export_dataset([eval_trials], out, ExportConfig(split=(0.75, 0.25, 0.0)))
    return out
