"""`slipkit run` as a user runs it: plan errors, the dry run, a run on the simulated rig, resume."""

from __future__ import annotations

from pathlib import Path

import pytest

from schemas.trial import TrialReader
from tests.cli import assert_clean_error, slipkit

PLAN = """
name = "cli"
surfaces = ["planar"]
forces = [5.0]

[rig.force]
approach_speed_mps = 0.01

[[maneuvers]]
kind = "asterisk"
speeds = [0.05]
directions = [0]
stroke_length_m = 0.01
pause_before_s = 0.2
pause_turn_s = 0.1
pause_after_s = 0.2
"""


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            ("forces = [5.0]", "forces = [2.5, 5.0, 12.0]"),
            "error: plan.forces[2]: 12.0 N exceeds the force limit 10.0 N",
        ),
        (
            ("speeds = [0.05]", "speeds = [0.05, 0.4]"),
            "error: plan.maneuvers[0].speeds[1]: 0.4 m/s exceeds the speed limit 0.25 m/s",
        ),
        (
            ('surfaces = ["planar"]', 'surfaces = ["planer"]'),
            "error: plan.surfaces[0]: 'planer' is not a surface; use one of planar, sphere, "
            "cylinder-x, cylinder-y",
        ),
        (
            ("stroke_length_m = 0.01", "stroke_lenght_m = 0.01"),
            "error: plan.maneuvers[0].stroke_lenght_m: unknown key; did you mean 'stroke_length_m'?",
        ),
        (("forces = [5.0]", "forces = [5.0"), "not valid TOML"),
    ],
)
def test_bad_plans_are_rejected_naming_key_and_value(
    tmp_path: Path, edit: tuple[str, str], message: str
) -> None:
    plan = tmp_path / "bad.toml"
    plan.write_text(PLAN.replace(*edit))
    assert_clean_error(slipkit("run", str(plan), "--dry-run"), message)


def test_dry_run_lists_trials_and_moves_nothing(tmp_path: Path) -> None:
    plan = tmp_path / "p.toml"
    plan.write_text(PLAN)
    result = slipkit("run", str(plan), "--dry-run", "--out", str(tmp_path / "out"))
    assert result.code == 0, result.err
    assert "cli-000-planar-translation-5cmps-5N-r0" in result.out
    assert "every parameter checked" in result.out
    assert "nothing moved" in result.out
    assert not (tmp_path / "out").exists()


def test_examples_dry_run() -> None:
    thesis = slipkit("run", "examples/thesis_campaign.toml", "--dry-run")
    assert thesis.code == 0, thesis.err
    assert "48 trials" in thesis.out
    demo = slipkit("run", "examples/demo_campaign.toml", "--dry-run", "--sim")
    assert demo.code == 0, demo.err
    assert "5 trials" in demo.out


@pytest.mark.slow
def test_sim_run_records_then_resume_skips(tmp_path: Path) -> None:
    plan = tmp_path / "p.toml"
    plan.write_text(PLAN)
    out = tmp_path / "out"
    first = slipkit("run", str(plan), "--sim", "--out", str(out))
    assert first.code == 0, first.err
    trial = out / "cli-000-planar-translation-5cmps-5N-r0.mcap"
    with TrialReader(trial) as reader:
        assert reader.trial.source == "simulated"
        assert reader.message_counts()["/maneuver/state"] > 200
    assert "done: 1 of 1 trials" in first.err

    again = slipkit("run", str(plan), "--sim", "--out", str(out))
    assert_clean_error(again, "1 of 1 trials are already recorded")
    resumed = slipkit("run", str(plan), "--sim", "--out", str(out), "--resume")
    assert resumed.code == 0, resumed.err
    assert "skipped cli-000-planar-translation-5cmps-5N-r0" in resumed.err
