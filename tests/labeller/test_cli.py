"""`slipkit label` and `slipkit export` as a user runs them: a subprocess, output, exit status."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from labeller.windowview import open_split
from tests.cli import assert_error_line, slipkit


def test_export_then_strict_failure(trial_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = slipkit(
        "export",
        str(trial_dir),
        "-o",
        str(out),
        "--format",
        "parquet,npz",
        "--window",
        "50",
        "--split",
        "0.6,0.2,0.2",
        "--seed",
        "3",
        "--slip-speed",
        "0.004",
        "--holdout",
        "surface=sphere",
    )
    assert proc.code == 0, proc.err
    assert "skipped corrupt.mcap" in proc.err and "labelling" in proc.err
    assert "train" in proc.out and "test" in proc.out
    card = json.loads((out / "card.json").read_text())
    assert card["config"]["window"]["length"] == 50 and card["config"]["formats"] == ["parquet", "npy"]
    assert card["config"]["label"]["slip_speed_mps"] == 0.004 and card["config"]["holdout"] == [
        "surface=sphere"
    ]
    assert (out / "npy" / "train" / "samples_counts.npy").exists()
    assert not (out / "npy" / "train" / "pressure_counts.npy").exists()
    assert_error_line(
        slipkit("export", str(trial_dir), "-o", str(tmp_path / "strict"), "--strict"),
        "3 of 9 trials are unusable",
    )
    assert not (tmp_path / "strict").exists()


def test_export_rejects_bad_options(trial_dir: Path, tmp_path: Path) -> None:
    assert_error_line(
        slipkit("export", str(trial_dir), "-o", str(tmp_path / "a"), "--split", "0.8,0.2"),
        "--split takes three fractions",
    )
    assert_error_line(
        slipkit("export", str(trial_dir), "-o", str(tmp_path / "b"), "--format", "hdf5"),
        "unknown format 'hdf5'",
    )
    assert_error_line(
        slipkit("export", str(trial_dir), "-o", str(tmp_path / "c"), "--holdout", "colour=red"),
        "holdout key must be one of",
    )


def test_export_writes_the_materialised_layout_on_request(trial_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = slipkit("export", str(trial_dir), "-o", str(out), "--format", "npy", "--npy-layout", "windows")
    assert proc.code == 0, proc.err
    tensor = np.load(out / "npy" / "train" / "pressure_counts.npy", mmap_mode="r")
    assert tensor.shape[1:] == (100, 6) and not (out / "npy" / "train" / "samples_counts.npy").exists()
    view = open_split(out, "train")
    assert len(view) == len(tensor) and view.windows(slice(0, 4)).tobytes() == tensor[:4].tobytes()
    bad = slipkit("export", str(trial_dir), "-o", str(tmp_path / "bad"), "--npy-layout", "tensor")
    assert bad.code == 2 and "Traceback" not in bad.err + bad.out
    assert "'tensor' is not one of 'samples', 'windows'" in bad.err and not (tmp_path / "bad").exists()


def test_label_prints_summaries(trial_dir: Path) -> None:
    proc = slipkit("label", str(trial_dir / "trial_0.mcap"), str(trial_dir / "trial_1.mcap"))
    assert proc.code == 0, proc.err
    assert "per stroke (2)" in proc.out  # trial_0 has /maneuver/state
    assert "slip segments (3)" in proc.out  # trial_1 has none
    assert "47.8% of labelled" in proc.out  # 550 of 1150
    assert_error_line(
        slipkit("label", str(trial_dir / "corrupt.mcap")), "1 of 1 trials could not be labelled"
    )
