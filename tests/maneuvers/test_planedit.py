"""Teaching a start pose into a plan file: the edit, what it leaves alone, and what it refuses."""

from __future__ import annotations

import math
import os
import re
import stat
from pathlib import Path

import pytest

from maneuvers.errors import PlanError
from maneuvers.plan import EXAMPLE_PLANS, load_plan
from maneuvers.planedit import rounded_pose, set_start_pose, surface_names, with_start_pose

RIG_POSE = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)
TAUGHT = (0.4123456789, -0.2987654321, 0.2101, 3.1415926535, -1e-9, 0.0123456789)
WRITTEN = (0.412346, -0.298765, 0.2101, 3.141593, 0.0, 0.012346)

PLAN = """\
# A plan with comments everywhere: teaching must keep every one of them.
name = "taught"   # the plan's name

surfaces = [
    "planar",       # the plate
    {name = "sphere", material = "plastic"},  # the ball
]
forces = [5.0]  # N

[rig]
# the old single start pose: stays, and stands in for the surfaces without one
start_pose = [0.40, -0.30, 0.205, 3.141592653589793, 0.0, 0.0]

[rig.safety]
workspace_min_m = [0.20, -0.50, 0.17]   # m
workspace_max_m = [0.60, -0.10, 0.45]

[[maneuvers]]
kind = "asterisk"
speeds = [0.05]
directions = ["primary"]
stroke_length_m = 0.01

# the pendulum on the plate only
[[maneuvers]]
kind = "pendulum"
surfaces = ["planar"]   # its own list
angular_speeds = [1.0]
amplitude_rad = 0.3
"""


@pytest.fixture
def plan_file(tmp_path: Path) -> Path:
    path = tmp_path / "taught.toml"
    path.write_text(PLAN, encoding="utf-8")
    return path


def changed_lines(before: str, after: str) -> list[tuple[str, str]]:
    """The (old, new) line pairs that differ (the edit never adds or removes lines)."""
    old, new = before.splitlines(keepends=True), after.splitlines(keepends=True)
    assert len(old) == len(new)
    return [(a, b) for a, b in zip(old, new, strict=True) if a != b]


def test_a_plain_surface_becomes_a_table_everywhere_it_is_listed_and_nothing_else_changes(
    plan_file: Path,
) -> None:
    assert set_start_pose(plan_file, "planar", TAUGHT) == plan_file
    after = plan_file.read_text(encoding="utf-8")
    pose = "[0.412346, -0.298765, 0.2101, 3.141593, 0.0, 0.012346]"
    assert changed_lines(PLAN, after) == [
        (
            '    "planar",       # the plate\n',
            f'    {{name = "planar", start_pose = {pose}}},       # the plate\n',
        ),
        (
            'surfaces = ["planar"]   # its own list\n',
            f'surfaces = [{{name = "planar", start_pose = {pose}}}]   # its own list\n',
        ),
    ]


def test_the_loaded_plan_starts_that_surfaces_trials_at_the_taught_pose(plan_file: Path) -> None:
    set_start_pose(plan_file, "planar", TAUGHT)
    plan = load_plan(plan_file)
    starts = {(t.surface.name, t.entry): plan.start_pose(t) for t in plan.trials}
    assert starts == {
        ("planar", 0): WRITTEN,
        ("planar", 1): WRITTEN,  # the pendulum's own surface list was taught too
        ("sphere", 0): pytest.approx(RIG_POSE),  # untaught: still the rig's
    }
    assert plan.rig.start_pose == pytest.approx(RIG_POSE)


def test_a_table_surface_keeps_its_keys_and_a_second_teach_replaces_the_pose(plan_file: Path) -> None:
    set_start_pose(plan_file, "sphere", TAUGHT)
    set_start_pose(plan_file, "sphere", (0.45, -0.25, 0.22, math.pi, 0.0, 0.0))
    (line,) = [b for _, b in changed_lines(PLAN, plan_file.read_text(encoding="utf-8"))]
    assert line == (
        '    {name = "sphere", material = "plastic", start_pose = [0.45, -0.25, 0.22, 3.141593, 0.0, 0.0]},'
        "  # the ball\n"
    )
    sphere = [t for t in load_plan(plan_file).trials if t.surface.name == "sphere"]
    assert {t.surface.material for t in sphere} == {"plastic"}
    assert {t.surface.start_pose for t in sphere} == {(0.45, -0.25, 0.22, 3.141593, 0.0, 0.0)}


@pytest.mark.parametrize(
    ("surface", "pose", "message"),
    [
        (
            "planar",
            (0.10, -0.30, 0.205, math.pi, 0.0, 0.0),
            "plan.maneuvers[0].speeds[0]: on planar: The start pose lies outside the workspace: "
            "x = 0.1000 m is below the workspace minimum 0.2000 m",
        ),
        (
            "sphere",
            (0.40, -0.30, 0.90, math.pi, 0.0, 0.0),
            "z = 0.9000 m is above the workspace maximum 0.4500 m",
        ),
        (
            "planar",
            (0.4, -0.3, math.nan, 0.0, 0.0, 0.0),
            "plan.surfaces[0].start_pose[2]: nan is not a finite",
        ),
        ("cylinder-x", RIG_POSE, "the plan lists no surface 'cylinder-x'; its surfaces: planar, sphere"),
    ],
)
def test_a_refused_pose_leaves_the_file_byte_identical(
    plan_file: Path, surface: str, pose: tuple[float, ...], message: str
) -> None:
    before = plan_file.read_bytes()
    stamp = plan_file.stat().st_mtime_ns
    with pytest.raises(PlanError, match=re.escape(message)):
        set_start_pose(plan_file, surface, pose)  # type: ignore[arg-type]  # any 6 numbers
    assert plan_file.read_bytes() == before
    assert plan_file.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in plan_file.parent.iterdir()) == ["taught.toml"]  # no temp file left


def test_crlf_line_endings_and_the_files_mode_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "crlf.toml"
    path.write_bytes(PLAN.replace("\n", "\r\n").encode())
    os.chmod(path, 0o640)
    set_start_pose(path, "sphere", TAUGHT)
    data = path.read_bytes()
    assert data.count(b"\r\n") == PLAN.count("\n") and b"\n" not in data.replace(b"\r\n", b"")
    assert stat.S_IMODE(path.stat().st_mode) == 0o640


def test_a_symlinked_plan_stays_a_link_to_the_edited_file(tmp_path: Path, plan_file: Path) -> None:
    link = tmp_path / "link.toml"
    link.symlink_to(plan_file)
    set_start_pose(link, "planar", TAUGHT)
    assert link.is_symlink()
    assert "start_pose = [0.412346" in plan_file.read_text(encoding="utf-8")


def test_an_unreadable_or_invalid_plan_is_refused(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="no such plan file"):
        set_start_pose(tmp_path / "missing.toml", "planar", TAUGHT)
    broken = tmp_path / "broken.toml"
    broken.write_text(PLAN.replace("forces = [5.0]", "forces = [5.0"))
    with pytest.raises(PlanError, match="not valid TOML"):
        set_start_pose(broken, "planar", TAUGHT)


def test_the_example_plans_can_be_taught(tmp_path: Path) -> None:
    for example in ("thesis_campaign.toml", "demo_campaign.toml"):
        path = tmp_path / example
        text = (EXAMPLE_PLANS / example).read_text(encoding="utf-8")
        path.write_text(text, encoding="utf-8")
        set_start_pose(path, "sphere", (0.41, -0.31, 0.21, math.pi, 0.0, 0.0))
        (old, new), *rest = changed_lines(text, path.read_text(encoding="utf-8"))
        assert old.startswith("surfaces = [") and '{name = "sphere", start_pose = [0.41, -0.31' in new
        assert len(rest) == (1 if example == "demo_campaign.toml" else 0)  # the demo's pendulum lists it


def test_surface_names_and_rounding() -> None:
    assert surface_names(EXAMPLE_PLANS / "thesis_campaign.toml") == (
        "planar",
        "sphere",
        "cylinder-x",
        "cylinder-y",
    )
    assert rounded_pose(TAUGHT) == WRITTEN
    assert math.copysign(1.0, rounded_pose(TAUGHT)[4]) == 1.0  # written as 0.0, never -0.0
    with pytest.raises(PlanError, match="expected 6 numbers"):
        rounded_pose((0.0, 1.0))
    assert with_start_pose(PLAN, "planar", TAUGHT) == with_start_pose(PLAN, "planar", WRITTEN)
