"""One rig model: a rig file supplies the rig, a plan's [rig] overrides it key by key."""

from __future__ import annotations

import pytest

from maneuvers.errors import PlanError
from maneuvers.plan import parse_plan
from maneuvers.planrig import recorder_rig, rig_file_defaults
from recorder.ft_mount import FtMount
from recorder.rigfile import read_rig_data

PLAN = {
    "surfaces": ["planar"],
    "forces": [5.0],
    "rig": {
        "start_pose": [0.40, -0.30, 0.205, 3.141592653589793, 0.0, 0.0],
        "force": {"approach_speed_mps": 0.01},
    },
    "maneuvers": [{"kind": "asterisk", "speeds": [0.05], "directions": [0], "stroke_length_m": 0.01}],
}
RIG = {
    "robot": {"url": "ur://10.0.0.2", "tcp_offset": [0, 0, 0.05, 0, 0, 0]},
    "takktile": {"url": "takktile://usb?serial=X1"},
    "recording": {"rate_hz": 125.0, "sync": "last"},
    "force": {
        "source": "ft300",
        "url": "ft300+serial:///dev/ttyUSB3",
        "tip_m": [0, 0, 0.07],
        "tool_mass_kg": 0.2,
    },
    "limits": {"max_force_n": 9.0, "max_speed_mps": 0.06, "workspace_min_m": [0.1, -0.6, 0.1]},
}


def with_rig(**rig: object) -> dict[str, object]:
    return {**PLAN, "rig": {**PLAN["rig"], **rig}}  # type: ignore[dict-item]


def test_the_rig_file_supplies_devices_force_sensor_and_limits() -> None:
    rig = parse_plan(PLAN, rig_file=read_rig_data(RIG)).rig
    assert (rig.robot_url, rig.takktile_url, rig.frame_rate_hz) == (
        "ur://10.0.0.2",
        "takktile://usb?serial=X1",
        125.0,
    )
    assert (rig.force_sensor, rig.force_url) == ("ft300", "ft300+serial:///dev/ttyUSB3")
    assert rig.force_mount == FtMount(tip_m=(0.0, 0.0, 0.07), tool_mass_kg=0.2)
    safety = rig.executor.safety
    assert (safety.max_force_n, safety.max_speed_mps, safety.workspace_min_m) == (9.0, 0.06, (0.1, -0.6, 0.1))
    assert safety.max_angular_speed_radps == 1.0  # neither sets it: the one default
    assert rig.executor.force.max_force_n == 9.0  # the regulator's limit follows the envelope's


def test_the_plan_overrides_the_rig_file_key_by_key() -> None:
    plan = with_rig(
        robot="ur://10.0.0.9", safety={"max_speed_mps": 0.08}, force_sensor={"tip_m": [0, 0, 0.09]}
    )
    rig = parse_plan(plan, rig_file=read_rig_data(RIG)).rig
    assert rig.robot_url == "ur://10.0.0.9" and rig.takktile_url == "takktile://usb?serial=X1"
    assert rig.executor.safety.max_speed_mps == 0.08 and rig.executor.safety.max_force_n == 9.0
    assert rig.force_url == "ft300+serial:///dev/ttyUSB3"  # the rest of [force] is still the file's
    assert rig.force_mount == FtMount(tip_m=(0.0, 0.0, 0.09), tool_mass_kg=0.2)


def test_the_rig_files_limits_bound_the_plan() -> None:
    rig = read_rig_data({"limits": {"max_speed_mps": 0.045}})
    with pytest.raises(
        PlanError, match=r"^plan\.rig: executor\.move_speed_mps 0\.05 m/s exceeds the speed limit 0\.045"
    ):
        parse_plan(PLAN, rig_file=rig)
    with pytest.raises(
        PlanError, match=r"^plan\.maneuvers\[0\]\.speeds\[0\]: 0\.05 m/s exceeds the speed limit 0\.045"
    ):
        parse_plan(with_rig(move_speed_mps=0.03), rig_file=rig)


def test_defaults_the_file_did_not_set_do_not_override_the_plan() -> None:
    # A rig file that says nothing of the force sensor leaves the plan's (the FT300) alone,
    # though a RigConfig's default force source is the TCP's.
    rig = parse_plan(PLAN, rig_file=read_rig_data({"robot": {"url": "ur://h"}})).rig
    assert rig.force_sensor == "ft300"
    assert rig_file_defaults(read_rig_data({"takktile": {"unit": 2}})) == {}  # the recorder's alone


def test_the_recorder_stores_the_merged_rig_over_the_rig_files_own_keys() -> None:
    rig_file = read_rig_data(RIG, source="rig.toml")
    plan = parse_plan(with_rig(safety={"max_force_n": 8.0}), rig_file=rig_file)
    stored = recorder_rig(plan, rig_file.config)
    assert stored.limits == plan.rig.executor.safety and stored.limits.max_force_n == 8.0
    assert stored.tcp_offset == (0.0, 0.0, 0.05, 0.0, 0.0, 0.0) and stored.sync == "last"  # the file's
    assert (stored.robot_url, stored.rate_hz, stored.source) == ("ur://10.0.0.2", 125.0, "rig.toml")
    assert stored.force_mount == plan.rig.force_mount
    assert stored.to_dict()["limits"]["max_speed_mps"] == 0.06
