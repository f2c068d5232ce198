"""`slipkit teach` as a user runs it: the pose read from a running (simulated) arm, or given, and
one `error:` line, the plan untouched, for each way it can go wrong."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import rtde_receive

from maneuvers.plan import load_plan
from sim.launcher import SimRig
from tests.cli import assert_clean_error, slipkit
from tests.maneuvers.test_planedit import PLAN


def plan_for(tmp_path: Path, robot_url: str = "ur://127.0.0.1", text: str = PLAN) -> Path:
    path = tmp_path / "taught.toml"
    path.write_text(text.replace("[rig]\n", f'[rig]\nrobot = "{robot_url}"\n', 1), encoding="utf-8")
    return path


def arm_pose(rig: SimRig) -> list[float]:
    """Ground truth: the pose the rig's controller reports to a plain ur-rtde client."""
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    try:
        return list(receive.getActualTCPPose())
    finally:
        receive.disconnect()


def taught(path: Path, surface: str) -> tuple[float, ...] | None:
    trials = [t for t in load_plan(path).trials if t.surface.name == surface]
    poses = {t.surface.start_pose for t in trials}
    assert len(poses) == 1, poses  # every listing of the surface was taught alike
    return poses.pop()


@pytest.mark.parametrize("from_plan", [True, False], ids=["plan-robot", "--robot"])
def test_teach_reads_the_arms_pose(sim_rig: SimRig, tmp_path: Path, from_plan: bool) -> None:
    path = plan_for(tmp_path, sim_rig.robot_url if from_plan else "ur://127.0.0.254")
    robot = [] if from_plan else ["--robot", sim_rig.robot_url]
    result = slipkit("teach", str(path), "--surface", "planar", *robot, timeout=60)
    assert result.code == 0, result
    truth = arm_pose(sim_rig)  # the arm is at rest at home: the same pose before and after
    pose = taught(path, "planar")
    assert pose is not None
    assert pose == pytest.approx(truth, abs=1e-6)  # written to 6 decimals
    line = f"taught planar: start_pose = [{', '.join(repr(v) for v in pose)}] → {path}"
    assert result.out.strip() == line
    assert taught(path, "sphere") is None  # untouched: the rig's start pose stands in


def test_teach_with_a_given_pose_needs_no_robot(tmp_path: Path) -> None:
    path = plan_for(tmp_path, "ur://127.0.0.254")  # nothing listens there
    result = slipkit("teach", str(path), "--surface", "sphere", "--pose", "0.41,-0.31,0.21,3.14159265,0,0")
    assert result.code == 0, result
    assert (
        result.out.strip() == f"taught sphere: start_pose = [0.41, -0.31, 0.21, 3.141593, 0.0, 0.0] → {path}"
    )
    assert taught(path, "sphere") == (0.41, -0.31, 0.21, 3.141593, 0.0, 0.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--surface", "planar", "--pose", "0.4,-0.3"], "error: --pose: expected 6 numbers X,Y,Z,RX,RY,RZ"),
        (["--surface", "planar", "--pose", "0.4,-0.3,nan,0,0,0"], "error: --pose: expected 6 numbers"),
        (
            ["--surface", "cylinder-x"],
            "error: --surface: the plan lists no surface 'cylinder-x'; its surfaces: planar, sphere",
        ),
        (["--surface", "planar"], "error: cannot connect to the UR controller at 127.0.0.254"),
        (
            ["--surface", "planar", "--pose", f"0.1,-0.3,0.205,{math.pi},0,0"],
            "error: plan.maneuvers[0].speeds[0]: on planar: The start pose lies outside the workspace: "
            "x = 0.1000 m is below the workspace minimum 0.2000 m",
        ),
    ],
)
def test_errors_are_one_line_and_leave_the_plan_untouched(
    tmp_path: Path, args: list[str], message: str
) -> None:
    path = plan_for(tmp_path, "ur://127.0.0.254")
    before = path.read_bytes()
    result = slipkit("teach", str(path), *args, timeout=60)
    assert_clean_error(result, message)
    assert result.elapsed_s < 30, result
    assert path.read_bytes() == before


def test_the_arms_pose_outside_the_workspace_is_refused(sim_rig: SimRig, tmp_path: Path) -> None:
    # the rig's arm rests at z = 0.25 m: above this plan's workspace
    text = PLAN.replace("workspace_max_m = [0.60, -0.10, 0.45]", "workspace_max_m = [0.60, -0.10, 0.24]")
    path = plan_for(tmp_path, sim_rig.robot_url, text)
    before = path.read_bytes()
    result = slipkit("teach", str(path), "--surface", "planar", timeout=60)
    assert_clean_error(result, "on planar: The start pose lies outside the workspace: z = 0.2500 m")
    assert path.read_bytes() == before


def test_an_unreadable_plan_is_one_error(tmp_path: Path) -> None:
    result = slipkit("teach", str(tmp_path / "missing.toml"), "--surface", "planar", "--pose", "0,0,0,0,0,0")
    assert_clean_error(result, f"error: {tmp_path / 'missing.toml'}: no such plan file")
