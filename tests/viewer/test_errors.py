"""Bad inputs give the viewer's error with a message saying what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.writer import Writer

from schemas.trial import TrialWriter
from sim.synthetic_maneuver import Script, trial_info
from viewer import TrialInputError, ViewerError, outputs_for, read_trial, save_trial


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrialInputError, match=r"missing\.mcap: no such file; give the path of a trial"):
        read_trial(tmp_path / "missing.mcap")


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(TrialInputError, match="is a directory"):
        read_trial(tmp_path)


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("not a recording\n")
    with pytest.raises(
        TrialInputError, match=r"notes\.mcap: not an MCAP file; slipkit view needs a trial file"
    ):
        read_trial(path)


def test_mcap_that_is_not_a_trial(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="test")
        writer.finish()  # type: ignore[no-untyped-call]
    with pytest.raises(TrialInputError, match="not a slipkit trial"):
        read_trial(path)


def test_trial_without_samples(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    with TrialWriter(path, trial=trial_info("empty")):
        pass
    with pytest.raises(TrialInputError, match=r"no /sync/sample stream to view"):
        read_trial(path)


def test_output_must_be_rrd_in_an_existing_folder(trial: tuple[Path, Script], tmp_path: Path) -> None:
    with pytest.raises(ViewerError, match=r"saved as \.rrd files"):
        save_trial(trial[0], tmp_path / "out.mcap")
    with pytest.raises(ViewerError, match=r"output directory .* does not exist"):
        save_trial(trial[0], tmp_path / "no" / "out.rrd")


def test_several_trials_need_a_directory(tmp_path: Path) -> None:
    trials = [tmp_path / "a.mcap", tmp_path / "b.mcap"]
    with pytest.raises(ViewerError, match="give a directory to --save"):
        outputs_for(trials, tmp_path / "both.rrd")
    assert outputs_for(trials, tmp_path / "out") == [tmp_path / "out" / "a.rrd", tmp_path / "out" / "b.rrd"]
    assert outputs_for(trials[:1], None) == [tmp_path / "a.rrd"]
    assert outputs_for([tmp_path / "c.mcap.partial"], None) == [tmp_path / "c.partial.rrd"]
