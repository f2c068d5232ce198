"""rig.toml parsing and validation; the unit → channel mapping."""

from __future__ import annotations

from pathlib import Path

import pytest

from recorder.channels import default_unit, unit_channels
from recorder.errors import RecorderConfigError
from recorder.limits import SafetyLimits
from recorder.rigfile import RigConfig, load_rig, parse_rig, read_rig

EXAMPLE = """
[robot]
url = "ur://192.168.1.10"
tcp_offset = [0, 0, 0.05, 0, 0, 0]

[takktile]
url = "takktile://usb?serial=ABC"
unit = 1
sensor_to_tcp = [0, 0, -0.01, 0, 0, 3.14159]

[recording]
rate_hz = 125
sync = "last"

[force]
source = "tcp"

[limits]
max_force_n = 7.5
workspace_min_m = [-1, -1, 0]
workspace_max_m = [1, 1, 1]
"""


def test_example_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    path.write_text(EXAMPLE)
    rig = load_rig(path)
    assert rig.robot_url == "ur://192.168.1.10" and rig.tcp_offset == (0.0, 0.0, 0.05, 0.0, 0.0, 0.0)
    assert rig.takktile_url == "takktile://usb?serial=ABC" and rig.unit == 1
    assert (rig.rate_hz, rig.sync, rig.force_source) == (125.0, "last", "tcp")
    assert rig.limits.max_force_n == 7.5 and rig.limits.workspace_min_m == (-1.0, -1.0, 0.0)
    assert rig.source == str(path)


def test_flags_override_the_file_and_none_means_not_given() -> None:
    rig = parse_rig({"robot": {"url": "ur://a"}, "recording": {"rate_hz": 50}})
    over = rig.with_overrides(robot_url="ur://b", rate_hz=None, unit=2)
    assert (over.robot_url, over.rate_hz, over.unit) == ("ur://b", 50.0, 2)
    with pytest.raises(RecorderConfigError, match="unknown rig setting"):
        rig.with_overrides(colour="red")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"robot": {"adress": "x"}}, r"robot\.adress: unknown key \(known: rtde_frequency_hz, tcp_off"),
        ({"camera": {}}, r"unknown table \[camera\]"),
        ({"robot": {"url": "http://x"}}, "ur://HOST"),
        ({"takktile": {"url": "usb"}}, "takktile://usb"),
        ({"takktile": {"unit": 8}}, "row 0..7"),
        ({"takktile": {"unit": "0"}}, r"takktile\.unit: expected an integer, got '0'"),
        ({"recording": {"rate_hz": 0}}, "1..1000 Hz"),
        ({"recording": {"sync": "nearest"}}, "interpolate, last"),
        ({"robot": {"tcp_offset": [0, 0, 0]}}, r"robot\.tcp_offset: expected 6 numbers, got 3"),
        ({"force": {"source": "wrist"}}, "force source"),
        ({"limits": {"max_force_n": -1}}, "max_force_n must be positive"),
        ({"limits": {"workspace_min_m": [1, 0, 0], "workspace_max_m": [0, 1, 1]}}, "below"),
        ({"limits": {"speed": 1}}, "unknown key"),
        ({"limits": {"max_force_n": 1000}}, r"limits\.max_force_n: 1000 N exceeds the ceiling 10 N"),
        ({"limits": {"max_speed_mps": True}}, r"limits\.max_speed_mps: expected a number, got True"),
        ({"recordng": {}}, r"unknown table \[recordng\]; did you mean \[recording\]\?"),
    ],
)
def test_invalid_settings_name_the_problem(data: dict[str, object], message: str) -> None:
    with pytest.raises(RecorderConfigError, match=message):
        parse_rig(data)


@pytest.mark.parametrize(
    ("key", "suggested"),
    [
        ("max_speed_mp", "max_speed_mps"),
        ("max_force", "max_force_n"),
        ("workspace_max", "workspace_max_m"),
        ("stale_after", "stale_after_s"),
    ],
)
def test_a_typo_in_a_safety_key_is_an_error_naming_the_likely_key(
    tmp_path: Path, key: str, suggested: str
) -> None:
    path = tmp_path / "rig.toml"
    path.write_text(f"[limits]\n{key} = 0.05\n")
    with pytest.raises(RecorderConfigError) as caught:
        load_rig(path)
    assert str(caught.value) == f"{path}: limits.{key}: unknown key; did you mean {suggested!r}?"


def test_the_file_says_which_keys_it_set(tmp_path: Path) -> None:
    path = tmp_path / "rig.toml"
    path.write_text(EXAMPLE)
    read = read_rig(path)
    assert read.config == load_rig(path)
    assert {"robot.url", "limits.max_force_n", "force.source", "takktile.unit"} <= read.given
    assert "limits.max_speed_mps" not in read.given  # a default, not the file's


def test_one_set_of_safety_defaults() -> None:
    # The more conservative of the two former models (docs/safety.md): 0.1 m/s, 1 rad/s, z >= 0.
    limits = parse_rig({}).limits
    assert limits == SafetyLimits()
    assert (limits.max_speed_mps, limits.max_angular_speed_radps) == (0.1, 1.0)
    assert limits.workspace_min_m == (-1.3, -1.3, 0.0) and limits.workspace_max_m == (1.3, 1.3, 1.3)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(RecorderConfigError, match="cannot read rig file"):
        load_rig(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot\n")
    with pytest.raises(RecorderConfigError, match="not valid TOML"):
        load_rig(bad)


def test_defaults() -> None:
    rig = RigConfig()
    assert rig.takktile_url == "takktile://usb" and rig.robot_url == "" and rig.unit is None


def test_units_map_columns_to_channels() -> None:
    alive = (0b111110, 0x3F, 0x3F, 0, 0, 0, 0, 0)  # row 0 lacks column 0
    assert default_unit(alive) == 1
    assert unit_channels(alive, 1) == [5, 6, 7, 8, 9, 10]
    assert unit_channels(alive, 0) == [None, 0, 1, 2, 3, 4]
    with pytest.raises(RecorderConfigError, match="no alive barometer"):
        unit_channels(alive, 3)
    with pytest.raises(RecorderConfigError, match="no row with all six"):
        default_unit((0b11, 0, 0, 0, 0, 0, 0, 0))
