"""`slipkit evaluate`: the report of a plug-in detector, and one clear error per bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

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
        "--trials", str(eval_trials), "--rate", "max", "-o", str(out),
    )  # fmt: skip
    # The baseline reads windows of 50 samples: refused before anything is written.
    assert_clean_error(result, "windows of 50 samples")
    assert not out.exists()
    result = slipkit(
        "evaluate", str(eval_dataset), "--detector", TINY, "--trials", str(eval_trials), "-o", str(out)
    )
    assert result.code == 0, result
    data = json.loads((out / "report.json").read_text())
    assert "accuracy" in result.out
    assert f"{100 * data['table_5_1']['weighted_f1']:.1f}" in result.out
    assert data["table_5_3"]["overall"]["transitions"] == 4
    assert (out / "output.png").is_file() and (out / "report.md").is_file()


@pytest.mark.slow
def test_evaluate_trial_files(eval_trials: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    result = slipkit("evaluate", str(eval_trials), "--detector", TINY, "-o", str(out))
    assert result.code == 0, result
    data = json.loads((out / "report.json").read_text())
    assert data["source"]["kind"] == "trials" and len(data["source"]["trials"]) == 4


def test_a_detector_spec_that_does_not_import(eval_dataset: Path, tmp_path: Path) -> None:
    result = slipkit(
        "evaluate", str(eval_dataset), "--detector", "no_such_module:X", "-o", str(tmp_path / "r")
    )
    assert_clean_error(result, "does not import")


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
