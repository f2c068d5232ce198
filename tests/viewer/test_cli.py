"""`slipkit view`: default output next to the trial, modes, and errors as one `error:` line."""

from __future__ import annotations

from pathlib import Path

from sim.synthetic_maneuver import Script
from tests.cli import invoke, slipkit
from tests.viewer.conftest import rows_by_entity
from viewer import TrialInputError
from viewer import entities as ent


def test_saves_next_to_the_trial(trial: tuple[Path, Script], tmp_path: Path) -> None:
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(trial[0].read_bytes())
    result = invoke("view", str(copy), "--raw-counts")
    assert result.exit_code == 0, result.output
    assert rows_by_entity(tmp_path / "copy.rrd")[ent.PRESSURE_COUNTS] == trial[1].samples
    assert "open with: rerun" in result.output


def test_several_trials_into_a_directory(
    trial: tuple[Path, Script], bare_trial: tuple[Path, Script], tmp_path: Path
) -> None:
    out = tmp_path / "rrd"
    result = invoke("view", str(trial[0]), str(bare_trial[0]), "--save", str(out))
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["bare.rrd", "slide.rrd"]


def test_modes_are_exclusive(trial: tuple[Path, Script], tmp_path: Path) -> None:
    result = invoke("view", str(trial[0]), "--spawn", "--save", str(tmp_path / "x.rrd"))
    assert "choose one of --save, --spawn and --serve-web" in str(result.exception)
    result = invoke("view", str(trial[0]), "--port", "9000")
    assert "needs --serve-web" in str(result.exception)


def test_bad_input_is_refused_before_writing(trial: tuple[Path, Script], tmp_path: Path) -> None:
    result = invoke("view", str(trial[0]), str(tmp_path / "missing.mcap"), "--save", str(tmp_path / "o"))
    assert isinstance(result.exception, TrialInputError)
    assert not (tmp_path / "o").exists()


def test_console_script_prints_one_error_line(tmp_path: Path) -> None:
    missing = tmp_path / "missing.mcap"
    done = slipkit("view", str(missing), timeout=60)
    assert done.code == 1
    assert done.err.strip() == f"error: {missing}: no such file; give the path of a trial (.mcap) file."
