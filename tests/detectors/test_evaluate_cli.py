"""`slipkit evaluate`: the report of a plug-in detector, and one clear error per bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from detectors.trialrun import load_samples
from labeller.config import ExportConfig
from schemas import topics
from schemas.trial import TrialReader
from slipkit.commands.evaluate import parse_baseline, parse_rate
from slipkit.errors import CliError
from tests.cli import assert_clean_error, slipkit

TINY = "tests.detectors.tiny:VarianceDetector"


@pytest.mark.slow
def test_evaluate_a_dataset_writes_the_report_and_prints_table_5_1(
    eval_dataset: Path, eval_trials: Path, tmp_path: Path
) -> None:
    out = tmp_path / "report"
    result = slipkit(
        "evaluate", str(eval_dataset), "--detector", TINY, "--baseline", "tests.detectors.tiny:short_window",
        "--trials", str(eval_trials), "--rate", "max", "--latency", "offline", "-o", str(out),
    )  # fmt: skip
    # The baseline reads windows of 50 samples: refused before anything is written.
    assert_clean_error(result, "windows of 50 samples")
    assert not out.exists()
    result = slipkit(
        "evaluate",
        str(eval_dataset),
        "--detector",
        TINY,
        "--trials",
        str(eval_trials),
        "--latency",
        "offline",
        "-o",
        str(out),
    )  # fmt: skip  (the synthetic trials have no raw streams to replay)
    assert result.code == 0, result
    data = json.loads((out / "report.json").read_text())
    assert "accuracy" in result.out
    assert f"{100 * data['table_5_1']['weighted_f1']:.1f}" in result.out
    assert data["table_5_3"]["overall"]["transitions"] == 4
    assert (out / "output.png").is_file() and (out / "report.md").is_file()


@pytest.mark.slow
def test_evaluate_trial_files(eval_trials: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    result = slipkit("evaluate", str(eval_trials), "--detector", TINY, "--latency", "offline", "-o", str(out))
    assert result.code == 0, result
    data = json.loads((out / "report.json").read_text())
    assert data["source"]["kind"] == "trials" and len(data["source"]["trials"]) == 4


def test_a_detector_spec_that_does_not_import(eval_dataset: Path, tmp_path: Path) -> None:
    result = slipkit(
        "evaluate", str(eval_dataset), "--detector", "no_such_module:X", "-o", str(tmp_path / "r")
    )
    assert_clean_error(result, "cannot import 'no_such_module'")


def test_a_dataset_without_test_split(no_test_dataset: Path, tmp_path: Path) -> None:
    result = slipkit("evaluate", str(no_test_dataset), "--detector", TINY, "-o", str(tmp_path / "r"))
    assert_clean_error(result, "has no test split")


def test_a_report_path_that_is_a_file(eval_dataset: Path, tmp_path: Path) -> None:
    taken = tmp_path / "taken"
    taken.write_text("keep me")
    result = slipkit("evaluate", str(eval_dataset), "--detector", TINY, "-o", str(taken))
    assert_clean_error(result, "not a directory")
    assert taken.read_text() == "keep me"


def test_rate_and_baseline_options_parse() -> None:
    assert parse_rate("1") == 1.0 and parse_rate("max") is None and parse_rate("2.5") == 2.5
    for bad in ("fast", "0", "-1", "inf", "nan"):
        with pytest.raises(CliError, match="--rate"):
            parse_rate(bad)
    assert parse_baseline("psd") == ("psd", None)
    assert parse_baseline("psd:models/psd.npz") == ("psd", Path("models/psd.npz"))
    assert parse_baseline("pkg.mod:Make") == ("pkg.mod:Make", None)
    assert parse_baseline("pkg.mod:Make:m.npz") == ("pkg.mod:Make", Path("m.npz"))


def test_latency_by_replay_needs_trials_with_raw_streams(eval_trials: Path, tmp_path: Path) -> None:
    result = slipkit("evaluate", str(eval_trials), "--detector", TINY, "-o", str(tmp_path / "r"))
    # found once the scoring is done: the progress of the work so far, then one error line
    assert result.code != 0 and "Traceback" not in result.err, result
    last = result.err.strip().splitlines()[-1]
    assert last.startswith("error: ") and "no /takktile/raw" in last and "--latency offline" in last


@pytest.mark.slow
def test_the_replayed_outputs_are_the_detectors_answers_on_the_recorded_windows(moving_trial: Path) -> None:
    """`--latency replay`: the trial replayed through the recorder's loop with the detector live;
    every answer is the detector's on the recorded window ending at its stamp (ground truth: the
    trial's own /sync/sample)."""
    from slipkit.commands.evaluate import replay_outputs
    from tests.detectors.tiny import VarianceDetector

    detector = VarianceDetector()
    samples = load_samples(moving_trial, ExportConfig())
    stream = replay_outputs(2.0)(moving_trial, samples, detector)
    with TrialReader(moving_trial) as reader:
        sync = reader.frame(topics.SYNC_SAMPLE).sort("seq")
    stamps = sync["stamp_ns"].to_numpy()
    counts = np.stack([sync[f"pressure_zeroed_counts_{i}"].to_numpy() for i in range(6)], axis=1)
    assert len(stream.stamp_ns) > 0.5 * (len(sync) - detector.input.window)  # twice real time: most answered
    ends = np.searchsorted(stamps, stream.stamp_ns)
    assert np.array_equal(stamps[ends], stream.stamp_ns)
    w = detector.input.window
    windows = np.stack([counts[e - w + 1 : e + 1] for e in ends]).astype(np.float32)
    np.testing.assert_allclose(stream.probability, detector.predict(windows), rtol=1e-6)
