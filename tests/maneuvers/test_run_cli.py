"""`slipkit run` as a user runs it: plan errors, the dry run, a run on the simulated rig, resume."""

from __future__ import annotations

from pathlib import Path

import pytest

from maneuvers.plan import EXAMPLE_PLANS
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
            "error: plan.maneuvers[0].speeds[1]: 0.4 m/s exceeds the speed limit 0.1 m/s",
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
    thesis = slipkit("run", str(EXAMPLE_PLANS / "thesis_campaign.toml"), "--dry-run")
    assert thesis.code == 0, thesis.err
    assert "48 trials" in thesis.out
    demo = slipkit("run", str(EXAMPLE_PLANS / "demo_campaign.toml"), "--dry-run", "--sim")
    assert demo.code == 0, demo.err
    assert "6 trials" in demo.out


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


RIG = """
[robot]
tcp_offset = [0, 0, 0.05, 0, 0, 0]   # the recorder's alone: kept in the trial's rig

[limits]
max_force_n = 9.0
max_speed_mps = 0.08
max_angular_speed_radps = 0.8
"""


def test_run_uses_the_rig_files_values_and_the_plan_overrides_them(tmp_path: Path) -> None:
    plan, rig = tmp_path / "p.toml", tmp_path / "rig.toml"
    plan.write_text(PLAN)
    rig.write_text(RIG)
    from_rig = slipkit(
        "run", str(plan), "--rig", str(rig), "--dry-run", "--sim", "--out", str(tmp_path / "o")
    )
    assert from_rig.code == 0, from_rig.err
    assert "envelope: force ≤ 9 N, speed ≤ 0.08 m/s, ω ≤ 0.8 rad/s" in from_rig.out
    plan.write_text(PLAN + "\n[rig.safety]\nmax_speed_mps = 0.06\n")
    overridden = slipkit(
        "run", str(plan), "--rig", str(rig), "--dry-run", "--sim", "--out", str(tmp_path / "o")
    )
    assert overridden.code == 0, overridden.err
    assert "envelope: force ≤ 9 N, speed ≤ 0.06 m/s, ω ≤ 0.8 rad/s" in overridden.out
    rig.write_text("[limits]\nmax_speed_mps = 0.04\n")  # below the plan's 0.05 m/s strokes
    bounded = slipkit("run", str(slow_moves_plan(tmp_path)), "--rig", str(rig), "--dry-run", "--sim")
    assert_clean_error(bounded, "0.05 m/s exceeds the speed limit 0.04 m/s")


def slow_moves_plan(tmp_path: Path) -> Path:
    """PLAN with moves to the start pose below 0.04 m/s (the default 0.05 m/s would trip first)."""
    path = tmp_path / "slow-moves.toml"
    path.write_text(PLAN.replace("[rig.force]", "[rig]\nmove_speed_mps = 0.03\n\n[rig.force]"))
    return path


def test_a_typo_in_the_rig_files_safety_key_is_one_error_with_a_suggestion(tmp_path: Path) -> None:
    plan, rig = tmp_path / "p.toml", tmp_path / "rig.toml"
    plan.write_text(PLAN)
    rig.write_text("[limits]\nmax_sped_mps = 0.05\n")
    result = slipkit("run", str(plan), "--rig", str(rig), "--dry-run", "--sim")
    line = assert_clean_error(result, "limits.max_sped_mps")
    assert line == f"error: {rig}: limits.max_sped_mps: unknown key; did you mean 'max_speed_mps'?"


@pytest.mark.slow
def test_a_sim_run_records_the_merged_rig_in_the_trial(tmp_path: Path) -> None:
    plan, rig = tmp_path / "p.toml", tmp_path / "rig.toml"
    # the plan's beats the file's 9 N; 10 N (the ceiling), clear of the 5 N target's overshoot on a starved
    # machine (8.8 N once beside two other test runs): this test is about the merge, not the limit
    plan.write_text(PLAN + "\n[rig.safety]\nmax_force_n = 10.0\n")
    rig.write_text(RIG)
    out = tmp_path / "out"
    result = slipkit("run", str(plan), "--rig", str(rig), "--sim", "--out", str(out))
    assert result.code == 0, result.err
    with TrialReader(out / "cli-000-planar-translation-5cmps-5N-r0.mcap") as reader:
        software, info = reader.software, reader.rig
    assert software is not None and info is not None
    stored = software.configuration["rig"]
    assert stored["limits"]["max_force_n"] == 10.0  # the plan's
    assert stored["limits"]["max_speed_mps"] == 0.08 and stored["limits"]["max_angular_speed_radps"] == 0.8
    assert stored["limits"]["workspace_min_m"] == [-1.3, -1.3, 0.0]  # neither sets it: the default
    assert stored["source"] == str(rig)
    assert stored["tcp_offset"] == [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]
    assert info.tcp_offset == (0.0, 0.0, 0.05, 0.0, 0.0, 0.0)
