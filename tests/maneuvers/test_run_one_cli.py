"""`slipkit run-one` as a user runs it: one asterisk on the simulated rig recorded as a trial of the
plan, the dry run, and one `error:` line for each kind of mistake."""

from __future__ import annotations

from pathlib import Path

import pytest

from schemas.trial import TrialReader
from tests.cli import assert_clean_error, slipkit
from tests.maneuvers.test_run_cli import PLAN

#: Four 5 mm strokes with short pauses: a trial of a few seconds.
SHORT = ("--kind", "asterisk", "--speed", "0.05", "--directions", "primary", "--stroke-length", "0.005",
         "--pauses", "0.2,0.05,0.05,0.2", "--force", "5")  # fmt: skip


def plan_file(tmp_path: Path) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(PLAN)
    return path


@pytest.mark.slow
def test_one_asterisk_on_the_simulated_rig_is_recorded_as_a_trial_of_the_plan(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = slipkit("run-one", str(plan_file(tmp_path)), "--surface", "planar", *SHORT, "--sim",
                     "--out", str(out), timeout=180)  # fmt: skip
    assert result.code == 0, result
    (trial,) = out.glob("*.mcap")
    assert trial.name.startswith("manual-") and trial.name.endswith(
        "-cli-planar-translation-5cmps-5N-r0.mcap"
    )
    assert "done: 1 of 1 trials" in result.err
    with TrialReader(trial) as reader:
        info, software = reader.trial, reader.software
        counts = reader.message_counts()
    assert info.trial_id == trial.stem
    assert (info.maneuver, info.surface, info.speed_mps, info.target_force_n) == (
        "translation",
        "planar",
        0.05,
        5.0,
    )
    assert (info.stroke_length_m, info.source, info.plan) == (0.005, "simulated", "cli:manual")
    assert software is not None
    assert software.configuration["trial"]["directions_deg"] == [0.0, 90.0, 180.0, 270.0]
    assert counts["/maneuver/state"] > 100


def test_the_dry_run_lists_the_one_trial_and_moves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = slipkit("run-one", str(plan_file(tmp_path)), "--surface", "planar", *SHORT, "--repeats", "2",
                     "--sim", "--dry-run", "--out", str(out))  # fmt: skip
    assert result.code == 0, result
    assert "plan cli: 2 trials" in result.out
    assert "-cli-planar-translation-5cmps-5N-r1" in result.out
    assert "nothing moved" in result.out
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("--surface", "planar", "--kind", "asterisk", "--speed", "0.4", "--force", "5"),
            "error: plan.maneuvers[0].speeds[0]: 0.4 m/s exceeds the speed limit 0.1 m/s",
        ),
        (
            ("--surface", "planar", "--kind", "asterisk", "--speed", "0.05", "--force", "12"),
            "error: plan.forces[0]: 12.0 N exceeds the force limit 10.0 N",
        ),
        (
            ("--surface", "sphere", "--kind", "static", "--hold", "1", "--force", "5"),
            "error: plan.surfaces: the plan has no surface 'sphere'; its surfaces: planar",
        ),
        (
            ("--surface", "planar", "--kind", "static", "--hold", "1", "--speed", "0.05", "--force", "5"),
            "error: --speed does not apply to --kind static (it takes --hold)",
        ),
        (
            ("--surface", "planar", "--kind", "asterisk", "--force", "5"),
            "error: --kind asterisk needs --speed",
        ),
        (("--surface", "planar", "--kind", "twist", "--force", "5"), "error: --kind: 'twist' is not one of"),
        (
            (
                "--surface",
                "planar",
                "--kind",
                "asterisk",
                "--speed",
                "0.05",
                "--pauses",
                "1,2",
                "--force",
                "5",
            ),
            "error: --pauses: expected 4 numbers BEFORE,TURN,BETWEEN,AFTER (s), got '1,2'",
        ),
    ],
)
def test_mistakes_are_one_error_line(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    result = slipkit("run-one", str(plan_file(tmp_path)), *args, "--sim", "--out", str(tmp_path / "out"))
    assert_clean_error(result, message)
    assert not (tmp_path / "out").exists()
