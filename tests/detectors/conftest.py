"""Fixtures of the evaluation tests: synthetic trials on disk and datasets exported from them."""

from __future__ import annotations

from pathlib import Path

import pytest

from labeller.config import ExportConfig
from labeller.pipeline import export_dataset
from sim.synthetic_phases import TrialSpec, rotate, slide, static, write_trial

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
