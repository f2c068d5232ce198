"""`slipkit run --only/--next` and `slipkit mark` together, as an operator uses them: a trial marked
bad is refused by a plain run, recorded again by `--next`, its old file kept in OUT/rejected/."""

from __future__ import annotations

from pathlib import Path

import pytest

from maneuvers.plan import load_plan
from schemas.trial import TrialReader
from tests.cli import assert_clean_error, assert_error_line, slipkit
from tests.maneuvers.test_review import completed
from tests.maneuvers.test_run_cli import PLAN


@pytest.mark.slow
def test_a_trial_marked_bad_is_recorded_again_by_next(tmp_path: Path) -> None:
    plan_file, out = tmp_path / "p.toml", tmp_path / "out"
    plan_file.write_text(PLAN)
    out.mkdir()
    (trial,) = load_plan(plan_file).trials
    path = completed(out, trial)
    run = ("run", str(plan_file), "--sim", "--out", str(out))

    assert_clean_error(slipkit(*run, "--next"), f"error: every trial of plan cli is recorded in {out}")
    assert_clean_error(
        slipkit(*run, "--only", trial.name),
        f"error: {trial.name} is already recorded in {out}; `slipkit mark {path} --bad` it to record it "
        "again.",
    )
    typo = trial.name.replace("planar", "planer")
    assert_clean_error(
        slipkit(*run, "--only", typo), f"error: plan cli has no trial '{typo}'; the closest: {trial.name}"
    )
    assert_clean_error(
        slipkit(*run, "--only", trial.name, "--next"), "error: --only and --next exclude each other"
    )

    marked = slipkit("mark", str(path), "--bad", "--note", "slid off the edge")
    assert marked.out == f"marked {path.name} bad: slid off the edge\n", marked
    assert_clean_error(
        slipkit(*run), f"error: {path} is marked bad (slid off the edge); record it again with --resume"
    )
    dry = slipkit(*run, "--only", trial.name, "--dry-run")
    assert dry.code == 0 and "plan cli: 1 trials" in dry.out and trial.name in dry.out, dry

    again = slipkit(*run, "--next")
    assert again.code == 0, again
    assert f"recorded {trial.name}" in again.err and "done: 1 of 1 trials" in again.err
    with TrialReader(out / "rejected" / path.name) as reader:
        assert reader.review is not None and reader.review.note == "slid off the edge"
    with TrialReader(path) as reader:
        assert reader.review is None and reader.message_counts()["/sync/sample"] > 100
    assert_error_line(slipkit(*run, "--next"), "every trial of plan cli is recorded")
