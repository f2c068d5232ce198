"""One maneuver by hand as a plan's trial: the same trials as the same values in a plan file, the
base plan's rig and surface, the loader's errors."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from maneuvers.errors import PlanError
from maneuvers.oneoff import ManualManeuver, one_trial_plan
from maneuvers.plan import EXAMPLE_PLANS, Plan, TrialSpec, load_plan, parse_plan
from recorder.rigfile import read_rig

SPHERE_POSE = (0.41, -0.31, 0.21, math.pi, 0.0, 0.0)
BASE = f"""\
name = "base"
surfaces = ["planar", {{name = "sphere", start_pose = {list(SPHERE_POSE)}}}]
forces = [2.5, 5.0]
operator = "ada"

[rig]
start_pose = [0.40, -0.30, 0.205, 3.141592653589793, 0.0, 0.0]
control_rate_hz = 125.0

[rig.safety]
max_speed_mps = 0.12
workspace_min_m = [0.20, -0.50, 0.17]
workspace_max_m = [0.60, -0.10, 0.45]

[rig.force]
approach_speed_mps = 0.01

[[maneuvers]]
{{maneuver}}
"""
ASTERISK = 'kind = "asterisk"\nspeeds = [0.05]\ndirections = ["primary"]\nstroke_length_m = 0.01'

#: (ManualManeuver, the same values as a plan's [[maneuvers]] entry, the plan's forces, repeats)
CASES = [
    (
        ManualManeuver(
            kind="asterisk", speed_mps=0.05, directions="primary", stroke_length_m=0.01, force_n=5.0
        ),
        ASTERISK,
        "[5.0]",
        1,
    ),
    (
        ManualManeuver(
            kind="asterisk",
            speed_mps=0.1,
            directions=("oblique", 10.0),
            accel_mps2=1.0,
            pause_before_s=0.2,
            pause_turn_s=0.0,
            pause_between_s=0.1,
            pause_after_s=0.3,
            force_n=2.5,
            repeats=3,
        ),
        'kind = "asterisk"\nspeeds = [0.1]\ndirections = ["oblique", 10]\naccel_mps2 = 1.0\n'
        "pause_before_s = 0.2\npause_turn_s = 0.0\npause_between_s = 0.1\npause_after_s = 0.3",
        "[2.5]",
        3,
    ),
    (
        ManualManeuver(kind="pendulum", angular_speed_radps=0.8, amplitude_rad=0.3, swings=2, force_n=5.0),
        'kind = "pendulum"\nangular_speeds = [0.8]\namplitude_rad = 0.3\nswings = 2',
        "[5.0]",
        1,
    ),
    (ManualManeuver(kind="static", hold_s=1.5, force_n=4.0), 'kind = "static"\nhold_s = 1.5', "[4.0]", 1),
]


def base_plan(tmp_path: Path) -> Plan:
    path = tmp_path / "base.toml"
    path.write_text(BASE.replace("{maneuver}", ASTERISK))
    return load_plan(path)


def behaviour(trial: TrialSpec) -> tuple[object, ...]:
    """What a trial does (not what it is called)."""
    return (
        trial.surface,
        trial.kind,
        trial.maneuver,
        trial.profile,
        trial.target_force_n,
        trial.repeat,
        trial.info.speed_mps,
        trial.info.angular_speed_radps,
    )


@pytest.mark.parametrize("case", CASES, ids=["asterisk", "asterisk-all-keys", "pendulum", "static"])
@pytest.mark.parametrize("surface", ["planar", "sphere"])
def test_the_trials_are_those_of_the_same_values_in_a_plan_file(
    tmp_path: Path, case: tuple[ManualManeuver, str, str, int], surface: str
) -> None:
    maneuver, entry, forces, repeats = case
    base = base_plan(tmp_path)
    one = one_trial_plan(base, surface, maneuver, stamp="20250102T030405")
    sphere = f'{{name = "sphere", start_pose = {list(SPHERE_POSE)}}}'
    only = '"planar"' if surface == "planar" else sphere
    text = (
        BASE.replace("{maneuver}", entry)
        .replace("forces = [2.5, 5.0]", f"forces = {forces}\nrepeats = {repeats}")
        .replace(f'surfaces = ["planar", {sphere}]', f"surfaces = [{only}]")
    )
    written = tmp_path / "written.toml"
    written.write_text(text)
    expected = load_plan(written)
    assert len(one.trials) == len(expected.trials) == repeats
    assert [behaviour(t) for t in one.trials] == [behaviour(t) for t in expected.trials]
    assert [one.start_pose(t) for t in one.trials] == [expected.start_pose(t) for t in expected.trials]
    if surface == "sphere":
        assert one.start_pose(one.trials[0]) == SPHERE_POSE  # the surface's own, not the rig's
    assert one.rig == base.rig and one.output_dir == base.output_dir and one.source == base.source


def test_names_are_the_plans_own_never_and_say_manual(tmp_path: Path) -> None:
    base = base_plan(tmp_path)
    maneuver = ManualManeuver(kind="asterisk", speed_mps=0.05, directions="primary", force_n=5.0, repeats=2)
    one = one_trial_plan(base, "planar", maneuver, stamp="20250102T030405")
    assert [t.name for t in one.trials] == [
        "manual-20250102T030405-base-planar-translation-5cmps-5N-r0",
        "manual-20250102T030405-base-planar-translation-5cmps-5N-r1",
    ]
    assert not {t.name for t in one.trials} & {t.name for t in base.trials}
    info = one.trials[0].info
    assert (info.trial_id, info.plan, info.operator, info.surface) == (
        one.trials[0].name,
        "base:manual",
        "ada",
        "planar",
    )
    now = one_trial_plan(base, "planar", maneuver).trials[0].name
    assert re.fullmatch(r"manual-\d{8}T\d{6}-base-planar-translation-5cmps-5N-r0", now), now


@pytest.mark.parametrize(
    ("maneuver", "message"),
    [
        (
            ManualManeuver(kind="asterisk", speed_mps=0.4, force_n=5.0),
            "plan.maneuvers[0].speeds[0]: 0.4 m/s exceeds the speed limit 0.12 m/s",
        ),
        (
            ManualManeuver(kind="asterisk", speed_mps=0.05, force_n=12.0),
            "plan.forces[0]: 12.0 N exceeds the force limit 10.0 N",
        ),
        (
            ManualManeuver(kind="pendulum", angular_speed_radps=3.0, force_n=5.0),
            "plan.maneuvers[0].angular_speeds[0]: 3.0 rad/s exceeds the angular speed limit 1.0 rad/s",
        ),
        (
            ManualManeuver(kind="asterisk", speed_mps=0.05, force_n=5.0, repeats=0),
            "plan.repeats: 0 must be at least 1",
        ),
        (
            ManualManeuver(kind="asterisk", speed_mps=0.05, directions="sideways", force_n=5.0),
            "plan.maneuvers[0].directions[0]: 'sideways' is not a direction set",
        ),
        (
            ManualManeuver(kind="asterisk", speed_mps=0.05, stroke_length_m=0.3, force_n=5.0),
            "plan.maneuvers[0].stroke_length_m: 0.3 m exceeds the ceiling 0.1 m",
        ),
        (
            ManualManeuver(kind="static", hold_s=1.0, speed_mps=0.05, force_n=5.0),
            "plan.maneuvers[0].speeds: unknown key",
        ),
    ],
)
def test_invalid_values_are_the_loaders_errors(
    tmp_path: Path, maneuver: ManualManeuver, message: str
) -> None:
    with pytest.raises(PlanError, match=re.escape(message)):
        one_trial_plan(base_plan(tmp_path), "planar", maneuver)


def test_a_surface_the_plan_does_not_run_is_refused(tmp_path: Path) -> None:
    maneuver = ManualManeuver(kind="static", hold_s=1.0, force_n=5.0)
    with pytest.raises(PlanError, match="the plan has no surface 'cylinder-x'; its surfaces: planar, sphere"):
        one_trial_plan(base_plan(tmp_path), "cylinder-x", maneuver)


def test_the_rig_comes_back_equal_from_the_examples_a_rig_file_and_the_sim_default(tmp_path: Path) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text('[robot]\nurl = "ur://10.0.0.7"\n[limits]\nmax_angular_speed_radps = 1.2\n')
    plans = [
        load_plan(EXAMPLE_PLANS / "thesis_campaign.toml"),
        load_plan(EXAMPLE_PLANS / "demo_campaign.toml", rig_file=read_rig(rig)),
        parse_plan(
            {"surfaces": ["planar"], "forces": [5.0], "maneuvers": [{"kind": "static"}]},
            default_start_pose=(0.4, -0.3, 0.205, math.pi, 0.0, 0.0),
        ),
    ]
    maneuver = ManualManeuver(kind="static", hold_s=1.0, force_n=5.0)
    for plan in plans:
        assert one_trial_plan(plan, "planar", maneuver).rig == plan.rig
    demo = plans[1].rig  # the rig file's values the plan does not override, kept
    assert (demo.robot_url, demo.executor.safety.max_angular_speed_radps) == ("ur://10.0.0.7", 1.2)
