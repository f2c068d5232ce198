"""`slipkit record --detector` and `slipkit run --detector` as a user runs them: the detector's
answers and identity in the trial, its summary on the terminal, and bad options as one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from schemas import topics
from schemas.trial import TrialReader
from tests.cli import assert_clean_error, slipkit
from tests.maneuvers.test_run_cli import PLAN

PLUGIN = "tests.detectors.plugins:TrendDetector"
registry = pytest.importorskip("detectors.registry", reason="the detector loader is another branch's")


@pytest.mark.slow
def test_record_with_a_detector_writes_its_answers_and_names_it(tmp_path: Path) -> None:
    model = tmp_path / "model.npz"
    model.write_bytes(b"a plug-in reads its model its own way")
    result = slipkit(
        "record", str(tmp_path), "--sim", "--duration", "2", "--trial", "d", "--detector", PLUGIN,
        "--model", str(model),
    )  # fmt: skip
    assert result.code == 0, result
    assert f"detector {PLUGIN}, model {model}" in result.err
    assert "detector: " in result.out and "windows answered" in result.out
    with TrialReader(tmp_path / "d.mcap") as reader:
        counts = reader.message_counts()
        info = reader.detector
    assert info is not None and info.name == PLUGIN and info.model_path == str(model)
    assert counts[topics.SYNC_SAMPLE] == counts[topics.TAKKTILE_RAW]
    assert counts[topics.DETECTOR_OUTPUT] >= 0.9 * (counts[topics.SYNC_SAMPLE] - 19)


@pytest.mark.slow
def test_run_with_a_detector_records_its_answers_in_every_trial(tmp_path: Path) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    out = tmp_path / "out"
    out.mkdir()
    result = slipkit("run", str(plan), "--sim", "--out", str(out), "--detector", PLUGIN, timeout=300)
    assert result.code == 0, result
    trials = sorted(out.glob("*.mcap"))
    assert trials
    for path in trials:
        with TrialReader(path) as reader:
            counts = reader.message_counts()
            assert reader.detector is not None and reader.detector.name == PLUGIN
        assert counts[topics.DETECTOR_OUTPUT] >= 0.9 * (counts[topics.SYNC_SAMPLE] - 19)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--detector", "no_such_module:Thing"], "cannot import 'no_such_module'"),
        (["--detector", "tests.detectors.plugins:Missing"], "has no attribute 'Missing'"),
        (["--detector", "not-a-spec"], "nor module:attribute"),
    ],
)
def test_a_bad_detector_is_one_line_and_nothing_is_recorded(
    tmp_path: Path, args: list[str], message: str
) -> None:
    assert_clean_error(slipkit("record", str(tmp_path), "--sim", "--duration", "1", *args), message)
    assert not list(tmp_path.iterdir())
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    assert_clean_error(slipkit("run", str(plan), "--sim", "--dry-run", *args), message)
