"""Direction sectors, speed bins, trial conditions, holdout matching and maneuver attachment."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from labeller.annotate import (
    TrialConditions,
    attach_maneuver,
    direction_class,
    direction_kind_codes,
    speed_bin,
)
from labeller.config import Holdout
from labeller.errors import LabelConfigError
from schemas.metadata import TrialInfo


def _classes(angles_deg: list[float], speed: float = 0.01) -> list[int]:
    rad = np.radians(angles_deg)
    return [int(c) for c in direction_class(speed * np.cos(rad), speed * np.sin(rad), 0.003)]


def test_sectors_follow_the_prior_code() -> None:
    # class k is centred at atan2(vy, vx) + pi = (k - 1) * 45 deg
    assert _classes([-180, -135, -90, -45, 0, 45, 90, 135, 180]) == [1, 2, 3, 4, 5, 6, 7, 8, 1]


def test_sector_edges_sit_halfway_between_centres() -> None:
    assert _classes([22.4, 22.6, -22.4, -22.6, 157.4, 157.6]) == [5, 6, 5, 4, 8, 1]


def test_no_translational_slip_is_class_zero() -> None:
    assert _classes([10.0, 200.0], speed=0.003) == [0, 0]


def test_primary_and_oblique() -> None:
    codes = direction_kind_codes(np.arange(9, dtype=np.int8)).tolist()
    assert codes == [0, 1, 2, 1, 2, 1, 2, 1, 2]  # none, then odd primary / even oblique


@pytest.mark.parametrize(
    ("speed", "omega", "expected"),
    [
        (0.05, None, "5cmps"),
        (0.075, None, "7cmps"),
        (0.1, None, "10cmps"),
        (None, 1.0, "1radps"),
        (None, None, "0cmps"),
        (0.0, 0.5, "0.5radps"),
    ],
)
def test_speed_bins_match_the_thesis_folders(speed: float | None, omega: float | None, expected: str) -> None:
    assert speed_bin(speed, omega) == expected


def _conditions(**kwargs: object) -> TrialConditions:
    base: dict[str, object] = {
        "trial_id": "t1",
        "maneuver": "asterisk",
        "speed_mps": 0.075,
        "target_force_n": 5.0,
        "direction_deg": 45.0,
    }
    return TrialConditions.from_trial(TrialInfo(**{**base, **kwargs}))  # type: ignore[arg-type]


def test_conditions_from_trial_metadata() -> None:
    c = _conditions(surface="cylinder", surface_axis="y", surface_radius_m=0.05)
    assert (c.curvature, c.speed_bin, c.group) == ("cylinder-y", "7cmps", "cylinder-y/asterisk")


@pytest.mark.parametrize(
    ("holdout", "expected"),
    [
        ("surface=cylinder", True),
        ("surface=cylinder-y", True),
        ("surface=cylinder-x", False),
        ("curvature=cylinder-y", True),
        ("speed=7cmps", True),
        ("speed=0.075", True),
        ("speed=5cmps,7cmps", True),
        ("speed=10cmps", False),
        ("force=5", True),
        ("force=5N", True),
        ("direction=45", True),
        ("maneuver=pendulum", False),
        ("trial=t1", True),
        ("material=foam", False),
    ],
)
def test_holdout_matching(holdout: str, expected: bool) -> None:
    c = _conditions(surface="cylinder", surface_axis="y", surface_radius_m=0.05)
    assert c.matches(Holdout.parse(holdout)) is expected


@pytest.mark.parametrize(
    ("text", "match"), [("sphere", "KEY=VALUE"), ("colour=red", "holdout key"), ("surface=", "non-empty")]
)
def test_bad_holdouts_are_refused(text: str, match: str) -> None:
    with pytest.raises(LabelConfigError, match=match):
        Holdout.parse(text)


def test_attach_maneuver_takes_the_latest_state() -> None:
    samples = pl.DataFrame({"stamp_ns": [100, 200, 300, 400]})
    states = pl.DataFrame({"stamp_ns": [150, 300], "phase": [4, 3], "stroke_index": [0, -1]})
    out = attach_maneuver(samples, states)
    assert out["stroke_index"].to_list() == [None, 0, -1, -1]
    assert out["maneuver_phase"].to_list() == [None, 4, 3, 3]
    assert out.columns == ["stamp_ns", "maneuver_phase", "stroke_index"]


def test_attach_maneuver_without_states_adds_null_columns() -> None:
    out = attach_maneuver(pl.DataFrame({"stamp_ns": [1, 2]}), None)
    assert out["stroke_index"].null_count() == 2
    assert out.schema["stroke_index"] == pl.Int32


def test_attach_maneuver_keeps_the_sample_order() -> None:
    samples = pl.DataFrame({"stamp_ns": [300, 100, 200]})
    states = pl.DataFrame({"stamp_ns": [0, 250], "phase": [1, 2], "stroke_index": [5, 6]})
    out = attach_maneuver(samples, states)
    assert out["stamp_ns"].to_list() == [300, 100, 200]
    assert out["stroke_index"].to_list() == [6, 5, 5]


def test_direction_of_a_pi_rotated_velocity() -> None:
    assert _classes([math.degrees(math.atan2(-1, -1))]) == [2]
