"""The label rule at its thresholds' edges, on hand-made frames."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from labeller.config import LabelConfig, WindowConfig
from labeller.errors import FrameError, LabelConfigError
from labeller.label import label_samples
from tests.labeller.conftest import DOWN, sample_frame, twist

EPS = 1e-9


def _label(frame: pl.DataFrame, config: LabelConfig | None = None) -> pl.DataFrame:
    return label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=config or LabelConfig())


def test_translation_threshold_is_strict() -> None:
    frame = sample_frame(
        speed=[
            twist(vx=0.003),
            twist(vx=0.003 + EPS),
            twist(vy=-0.003 - EPS),
            twist(vx=0.0022, vy=0.0022),
            twist(),
        ]
    )
    out = _label(frame)
    assert out["slip"].to_list() == [False, True, True, True, False]
    assert out["slip_type"].cast(pl.String).to_list() == [
        "none",
        "translation",
        "translation",
        "translation",
        "none",
    ]


def test_rotation_threshold_is_strict_and_signless() -> None:
    frame = sample_frame(
        speed=[twist(wz=0.2), twist(wz=0.2 + EPS), twist(wz=-0.2 - EPS), twist(vx=0.01, wz=0.5)]
    )
    out = _label(frame)
    assert out["slip"].to_list() == [False, True, True, True]
    assert out["slip_type"].cast(pl.String).to_list() == ["none", "rotation", "rotation", "both"]


def test_normal_velocity_is_not_slip() -> None:
    out = _label(sample_frame(speed=[twist(vz=0.05)]))
    assert out["slip"].to_list() == [False]
    assert out["sensor_vz_mps"][0] == pytest.approx(0.05)


def test_too_fast_is_invalid_from_the_limit_on() -> None:
    out = _label(sample_frame(speed=[twist(vx=0.3 - EPS), twist(vx=0.3), twist(vy=0.5)]))
    assert out["status"].cast(pl.String).to_list() == ["ok", "too_fast", "too_fast"]
    assert out["labelled"].to_list() == [True, False, False]
    assert out["slip"].to_list() == [True, None, None]


def test_contact_threshold_is_inclusive() -> None:
    out = _label(sample_frame(speed=[twist()] * 3, force_z=[0.5, 0.5 - EPS, -3.0]))
    assert out["status"].cast(pl.String).to_list() == ["ok", "no_contact", "ok"]
    assert out["normal_force_n"].to_list() == pytest.approx([0.5, 0.5, 3.0])


def test_robot_invalid_and_non_finite_rows_are_excluded() -> None:
    frame = sample_frame(
        speed=[twist(vx=0.1), twist(vx=math.nan), twist(vx=0.1)],
        robot_valid=[False, True, True],
        force_z=[0.0, 5.0, 5.0],
    )
    out = _label(frame)
    # robot_invalid wins over the missing contact of row 0.
    assert out["status"].cast(pl.String).to_list() == ["robot_invalid", "non_finite", "ok"]
    assert out["slip"].to_list() == [None, None, True]


def test_tcp_pointing_down_labels_in_the_sensor_frame() -> None:
    frame = sample_frame(speed=[twist(vy=0.01), twist(wz=0.3)], pose_rotvec=DOWN, force_z=4.0)
    out = _label(frame)
    assert out["sensor_vy_mps"][0] == pytest.approx(-0.01)
    assert out["sensor_wz_radps"][1] == pytest.approx(-0.3)
    assert out["normal_force_n"].to_list() == pytest.approx([4.0, 4.0])
    assert out["slip_type"].cast(pl.String).to_list() == ["translation", "rotation"]


def test_thresholds_are_configurable() -> None:
    config = LabelConfig(
        slip_speed_mps=0.01, slip_omega_radps=0.5, invalid_speed_mps=0.05, contact_force_n=2.0
    )
    frame = sample_frame(
        speed=[twist(vx=0.009), twist(vx=0.011), twist(wz=0.45), twist(vx=0.06), twist()],
        force_z=[5.0, 5.0, 5.0, 5.0, 1.5],
    )
    out = _label(frame, config)
    assert out["status"].cast(pl.String).to_list() == ["ok", "ok", "ok", "too_fast", "no_contact"]
    assert out["slip"].to_list() == [False, True, False, None, None]


def test_rows_are_numbered_and_input_columns_kept() -> None:
    frame = sample_frame(speed=[twist()] * 4)
    out = _label(frame)
    assert out["row"].to_list() == [0, 1, 2, 3]
    assert set(frame.columns) <= set(out.columns)
    np.testing.assert_array_equal(out["pressure_zeroed_counts_0"], frame["pressure_zeroed_counts_0"])


def test_missing_columns_are_named() -> None:
    frame = sample_frame(speed=[twist()]).drop("tcp_force_2", "robot_valid")
    with pytest.raises(FrameError, match="robot_valid"):
        _label(frame)
    with pytest.raises(FrameError, match="tcp_force_2"):
        _label(frame.with_columns(pl.lit(True).alias("robot_valid")))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"slip_speed_mps": -0.1}, "slip_speed_mps must be a finite number > 0"),
        ({"slip_omega_radps": math.nan}, "slip_omega_radps"),
        ({"slip_speed_mps": 0.4}, "must be below label.invalid_speed_mps"),
        ({"contact_force_n": 0.0}, "contact_force_n"),
    ],
)
def test_label_config_is_validated(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(LabelConfigError, match=match):
        LabelConfig(**kwargs)


def test_window_config_is_validated() -> None:
    with pytest.raises(LabelConfigError, match=r"window\.length"):
        WindowConfig(length=0)
    with pytest.raises(LabelConfigError, match="gap_factor"):
        WindowConfig(gap_factor=1.0)
