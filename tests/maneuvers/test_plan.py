"""Campaign plans: expansion into trials, metadata, estimates, and errors that name the key."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from maneuvers.errors import PlanError
from maneuvers.paths import AsteriskSpec, PendulumSpec
from maneuvers.plan import EXAMPLE_PLANS, load_plan, parse_plan

EXAMPLES = EXAMPLE_PLANS
START = [0.40, -0.30, 0.205, math.pi, 0.0, 0.0]


def _plan(**overrides: Any) -> dict[str, Any]:
    plan: dict[str, Any] = {
        "name": "t",
        "surfaces": ["planar", "sphere"],
        "forces": [2.5, 5.0],
        "rig": {
            "start_pose": list(START),
            "safety": {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
        },
        "maneuvers": [
            {"kind": "asterisk", "speeds": [0.05, 0.1], "directions": ["primary"]},
            {"kind": "pendulum", "surfaces": ["planar"], "forces": [5.0]},
        ],
    }
    plan.update(overrides)
    return plan


def test_expansion_order_names_and_metadata() -> None:
    plan = parse_plan(_plan())
    # planar: 2 speeds x 2 forces + 1 pendulum; sphere: 2 x 2.
    assert len(plan.trials) == 9
    assert [t.surface.name for t in plan.trials] == ["planar"] * 5 + ["sphere"] * 4
    first = plan.trials[0]
    assert first.name == "t-000-planar-translation-5cmps-2.5N-r0"
    assert first.info.trial_id == first.name
    assert first.info.maneuver == "translation"
    assert first.info.speed_mps == 0.05
    assert first.info.target_force_n == 2.5
    assert first.info.direction_deg is None  # several directions: they travel in /maneuver/state
    assert first.info.plan == "t:maneuvers[0]"
    assert isinstance(first.maneuver, AsteriskSpec)
    assert first.maneuver.directions_deg == (0.0, 90.0, 180.0, 270.0)
    pend = plan.trials[4]
    assert pend.info.maneuver == "rotation"
    assert pend.info.angular_speed_radps == 1.0
    assert isinstance(pend.maneuver, PendulumSpec)
    sphere = plan.trials[5]
    assert sphere.info.surface == "sphere"
    assert sphere.info.surface_radius_m == pytest.approx(0.0381)
    assert plan.output_dir == Path("trials/t")


def test_cylinder_metadata_and_single_direction() -> None:
    plan = parse_plan(
        _plan(
            surfaces=["cylinder-y"],
            forces=[2.5],
            maneuvers=[{"kind": "translation", "speeds": [0.075], "directions": [45]}],
        )
    )
    (trial,) = plan.trials
    assert trial.info.surface == "cylinder"
    assert trial.info.surface_axis == "y"
    assert trial.info.surface_radius_m == pytest.approx(0.0508)
    assert trial.info.curvature_label == "cylinder-y"
    assert trial.info.direction_deg == 45.0
    assert trial.name == "t-000-cylinder-y-translation-7.5cmps-2.5N-r0"


def test_estimates_cover_the_profile() -> None:
    plan = parse_plan(_plan())
    trial = plan.trials[0]
    est = plan.estimate(trial)
    assert est.duration_s > trial.profile.duration_s
    assert est.sync_samples == round(est.duration_s * 100)
    assert est.maneuver_states == round(est.duration_s * 125)


def test_repeats_and_output_template() -> None:
    plan = parse_plan(_plan(repeats=2, output={"directory": "out", "name": "{index}-{kind}-r{repeat}"}))
    assert len(plan.trials) == 18
    assert plan.trials[1].name == "1-asterisk-r1"
    assert plan.output_dir == Path("out")


def test_examples_load() -> None:
    thesis = load_plan(EXAMPLES / "thesis_campaign.toml")
    assert {t.surface.name for t in thesis.trials} == {"planar", "sphere", "cylinder-x", "cylinder-y"}
    assert {t.info.speed_mps for t in thesis.trials} == {0.05, 0.075, 0.10, None}
    assert {t.target_force_n for t in thesis.trials} == {2.5, 5.0, 7.5}
    assert {t.info.maneuver for t in thesis.trials} == {"translation", "rotation"}
    demo = load_plan(EXAMPLES / "demo_campaign.toml")
    total = sum(demo.estimate(t).duration_s for t in demo.trials)
    assert 30 < total < 75


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"forces": [2.5, 5.0, 12.0]}, r"^plan\.forces\[2\]: 12\.0 N exceeds the force limit 10\.0 N$"),
        ({"forces": [0.1]}, r"^plan\.forces\[0\]: 0\.1 N is not above the contact threshold 0\.5 N$"),
        ({"forces": ["five"]}, r"^plan\.forces\[0\]: expected a number \(N\), got 'five'$"),
        ({"forces": []}, r"^plan\.forces: expected a non-empty array"),
        ({"surfaces": ["planar", "cone"]}, r"^plan\.surfaces\[1\]: 'cone' is not a surface"),
        ({"surfaces": ["planar", "planar"]}, r"^plan\.surfaces: each surface may appear only once"),
        ({"repeats": 0}, r"^plan\.repeats: 0 must be at least 1$"),
        ({"forcse": [1.0]}, r"^plan\.forcse: unknown key; did you mean 'forces'\?$"),
        ({"maneuvers": []}, r"^plan\.maneuvers: expected at least one"),
        ({"maneuvers": [{"kind": "jump"}]}, r"^plan\.maneuvers\[0\]\.kind: 'jump' is not a maneuver"),
        ({"maneuvers": [{"kind": "asterisk"}]}, r"^plan\.maneuvers\[0\]\.speeds: missing"),
        (
            {"maneuvers": [{"kind": "asterisk", "speeds": [0.05, 0.5]}]},
            r"^plan\.maneuvers\[0\]\.speeds\[1\]: 0\.5 m/s exceeds the speed limit 0\.1 m/s$",  # the default
        ),
        (
            {"maneuvers": [{"kind": "asterisk", "speeds": [0.05], "directions": ["diagonal"]}]},
            r"^plan\.maneuvers\[0\]\.directions\[0\]: 'diagonal' is not a direction set",
        ),
        (
            {"maneuvers": [{"kind": "asterisk", "speeds": [0.05], "stroke_length_m": 0.5}]},
            r"^plan\.maneuvers\[0\]\.stroke_length_m: 0\.5 m exceeds the ceiling 0\.1 m$",
        ),
        (
            {
                "rig": {
                    "start_pose": list(START),
                    "safety": {"workspace_min_m": [0.35, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
                },
                "maneuvers": [{"kind": "asterisk", "speeds": [0.05], "stroke_length_m": 0.08}],
            },
            r"^plan\.maneuvers\[0\]\.speeds\[0\]: on planar: The maneuver's reach lies outside the workspace",
        ),
        (
            {"maneuvers": [{"kind": "asterisk", "speeds": [0.05], "sped": 1}]},
            r"^plan\.maneuvers\[0\]\.sped: unknown key; did you mean 'speeds'\?$",
        ),
        (
            {"maneuvers": [{"kind": "pendulum", "angular_speeds": [3.0]}]},
            r"^plan\.maneuvers\[0\]\.angular_speeds\[0\]: 3\.0 rad/s exceeds the angular speed limit",
        ),
        (
            {"maneuvers": [{"kind": "static", "hold_s": -1}]},
            r"^plan\.maneuvers\[0\]\.hold_s: -1 s must be positive$",
        ),
        (
            {"maneuvers": [{"kind": "static", "forces": [11]}]},
            r"^plan\.maneuvers\[0\]\.forces\[0\]: 11\.0 N exceeds the force limit 10\.0 N$",
        ),
        ({"output": {"name": "same"}}, r"^plan\.output\.name: trials 0 and 1 are both named 'same'"),
        ({"output": {"name": "{nope}"}}, r"^plan\.output\.name: '\{nope\}' cannot be filled"),
    ],
)
def test_bad_plans_name_the_key_and_value(overrides: dict[str, Any], message: str) -> None:
    with pytest.raises(PlanError, match=message):
        parse_plan(_plan(**overrides))


@pytest.mark.parametrize(
    ("rig", "message"),
    [
        (
            {"start_pose": [0.4, -0.3, 0.1, math.pi, 0, 0]},
            r"^plan\.rig\.start_pose: outside the workspace: z = 0\.1000 m is below",
        ),
        ({"start_pose": [0.4, -0.3]}, r"^plan\.rig\.start_pose: expected 6 numbers"),
        (
            {"safety": {"max_force_n": "ten"}},
            r"^plan\.rig\.safety\.max_force_n: expected a number, got 'ten'$",
        ),
        ({"safety": {"max_force_n": -1.0}}, r"^plan\.rig\.safety\.max_force_n must be positive"),
        ({"safety": {"workspace_min_m": [0, 0]}}, r"^plan\.rig\.safety\.workspace_min_m: expected 3 numbers"),
        ({"force": {"max_force_n": 12.0}}, r"^plan\.rig\.force\.max_force_n: set the force limit as"),
        ({"force": {"pid": {"kp_mps_per_n": -1.0}}}, r"^plan\.rig\.force\.pid: pid\.kp_mps_per_n must be"),
        (
            {"force": {"aproach_speed_mps": 0.1}},
            r"^plan\.rig\.force\.aproach_speed_mps: unknown key; did you mean",
        ),
        ({"move_speed_mps": 1.0}, r"^plan\.rig: executor\.move_speed_mps 1\.0 m/s exceeds the speed limit"),
        ({"robott": "ur://x"}, r"^plan\.rig\.robott: unknown key; did you mean 'robot'\?$"),
    ],
)
def test_bad_rig_settings_name_the_key(rig: dict[str, Any], message: str) -> None:
    plan = _plan()
    plan["rig"] = {**plan["rig"], **rig}
    with pytest.raises(PlanError, match=message):
        parse_plan(plan)


def test_lowered_force_limit_applies_to_forces() -> None:
    plan = _plan()
    plan["rig"]["safety"]["max_force_n"] = 4.0
    with pytest.raises(PlanError, match=r"^plan\.forces\[1\]: 5\.0 N exceeds the force limit 4\.0 N$"):
        parse_plan(plan)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="no such plan file"):
        load_plan(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("forces = [1.0,\n")
    with pytest.raises(PlanError, match=r"bad\.toml: not valid TOML"):
        load_plan(bad)
    good = tmp_path / "mine.toml"
    good.write_text('surfaces = ["planar"]\nforces = [5.0]\n[[maneuvers]]\nkind = "static"\n')
    plan = load_plan(good)
    assert plan.name == "mine"
    assert plan.trials[0].name == "mine-000-planar-static-hold-5N-r0"
