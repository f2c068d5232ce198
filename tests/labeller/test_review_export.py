"""Trials marked bad (`slipkit mark --bad`) are left out of exports, listed in the card, and carry a
`verdict` column in the catalogue."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from labeller.catalog import build_catalog, query
from labeller.config import ExportConfig
from labeller.errors import UnusableTrialError
from labeller.pipeline import export_dataset
from schemas.review import mark_trial
from tests.cli import slipkit


@pytest.fixture
def folder(good_trials: list[Path], tmp_path: Path) -> Path:
    """Four of the labeller's trials, trial_1 marked bad."""
    target = tmp_path / "trials"
    target.mkdir()
    for path in good_trials[:4]:
        shutil.copy(path, target / path.name)
    mark_trial(target / "trial_1.mcap", "bad", "slid off the edge")
    return target


def test_an_export_leaves_out_the_trials_marked_bad_and_lists_them(folder: Path, tmp_path: Path) -> None:
    result = export_dataset(
        [folder], tmp_path / "ds", ExportConfig(strict=True)
    )  # not a fault: strict passes
    assert result.marked_bad == (("trial_1.mcap", "slid off the edge"),)
    assert [t["trial_id"] for t in result.card["trials"]] == ["trial_0", "trial_2", "trial_3"]
    assert result.card["marked_bad"] == [{"file": "trial_1.mcap", "note": "slid off the edge"}]
    assert result.card["skipped"] == [] and result.card["config"]["include_bad"] is False
    readme = (tmp_path / "ds" / "README.md").read_text()
    assert "## Trials marked bad (left out)\n\n- trial_1.mcap: slid off the edge\n" in readme

    asked = export_dataset([folder], tmp_path / "all", ExportConfig(include_bad=True))
    assert [t["trial_id"] for t in asked.card["trials"]] == ["trial_0", "trial_1", "trial_2", "trial_3"]
    assert asked.card["marked_bad"] == [] and asked.card["config"]["include_bad"] is True


def test_an_export_of_only_bad_trials_says_so(folder: Path, tmp_path: Path) -> None:
    with pytest.raises(
        UnusableTrialError, match=r"none of the 1 trials is usable: 1 marked bad: trial_1\.mcap"
    ):
        export_dataset([folder / "trial_1.mcap"], tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_the_export_command_prints_the_trials_it_left_out(folder: Path, tmp_path: Path) -> None:
    result = slipkit("export", str(folder), "-o", str(tmp_path / "ds"), "--format", "parquet")
    assert result.code == 0, result
    assert "left out 1 trials marked bad: trial_1.mcap (--include-bad exports them)" in result.err


def test_the_catalogue_has_a_verdict_column(folder: Path) -> None:
    frame = build_catalog([folder]).frame
    verdicts = dict(zip(frame["trial_id"].to_list(), frame["verdict"].to_list(), strict=True))
    assert verdicts == {"trial_0": "", "trial_1": "bad", "trial_2": "", "trial_3": ""}
    assert sorted(query(frame, "verdict != 'bad'")["trial_id"].to_list()) == ["trial_0", "trial_2", "trial_3"]
    # a catalogue from before the column: its rows are read again, not left with a null verdict
    again = build_catalog([folder], frame.drop("verdict"))
    assert (again.read, again.reused) == (4, 0) and again.frame["verdict"].null_count() == 0
