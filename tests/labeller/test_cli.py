"""`slipkit label` and `slipkit export` as a user runs them: a subprocess, output, exit status."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "slipkit", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )


def _one_error_line(proc: subprocess.CompletedProcess[str], match: str) -> None:
    assert proc.returncode != 0, proc
    assert "Traceback" not in proc.stderr + proc.stdout
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and match in errors[0], proc.stderr


def test_export_then_strict_failure(trial_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = _run(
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
    assert proc.returncode == 0, proc.stderr
    assert "skipped corrupt.mcap" in proc.stderr and "labelling" in proc.stderr
    assert "train" in proc.stdout and "test" in proc.stdout
    card = json.loads((out / "card.json").read_text())
    assert card["config"]["window"]["length"] == 50 and card["config"]["formats"] == ["parquet", "npy"]
    assert card["config"]["label"]["slip_speed_mps"] == 0.004 and card["config"]["holdout"] == [
        "surface=sphere"
    ]
    assert (out / "npy" / "train" / "pressure_counts.npy").exists()
    _one_error_line(
        _run("export", str(trial_dir), "-o", str(tmp_path / "strict"), "--strict"),
        "3 of 9 trials are unusable",
    )
    assert not (tmp_path / "strict").exists()


def test_export_rejects_bad_options(trial_dir: Path, tmp_path: Path) -> None:
    _one_error_line(
        _run("export", str(trial_dir), "-o", str(tmp_path / "a"), "--split", "0.8,0.2"),
        "--split takes three fractions",
    )
    _one_error_line(
        _run("export", str(trial_dir), "-o", str(tmp_path / "b"), "--format", "hdf5"), "unknown format 'hdf5'"
    )
    _one_error_line(
        _run("export", str(trial_dir), "-o", str(tmp_path / "c"), "--holdout", "colour=red"),
        "holdout key must be one of",
    )


def test_label_prints_summaries(trial_dir: Path) -> None:
    proc = _run("label", str(trial_dir / "trial_0.mcap"), str(trial_dir / "trial_1.mcap"))
    assert proc.returncode == 0, proc.stderr
    assert "per stroke (2)" in proc.stdout  # trial_0 has /maneuver/state
    assert "slip segments (3)" in proc.stdout  # trial_1 has none
    assert "47.8% of labelled" in proc.stdout  # 550 of 1150
    _one_error_line(_run("label", str(trial_dir / "corrupt.mcap")), "1 of 1 trials could not be labelled")
