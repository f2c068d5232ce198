"""Velocity profiles: distances, durations, peak speeds and stroke directions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from maneuvers.errors import ManeuverError
from maneuvers.paths import (
    ALL_DIRECTIONS_DEG,
    AsteriskSpec,
    Pauses,
    PendulumSpec,
    Phase,
    Profile,
    Segment,
    StaticSpec,
    asterisk,
    build_profile,
    pendulum,
    static_hold,
    trapezoid,
)

DT = 1e-4


def _integrate(profile: Profile, start: float, end: float) -> NDArray[np.float64]:
    t = np.arange(start, end, DT) + DT / 2
    moved: NDArray[np.float64] = profile.sample(t).sum(axis=0) * DT
    return moved


@pytest.mark.parametrize("speed", [0.05, 0.075, 0.10])
def test_asterisk_strokes_go_out_in_their_direction_and_come_back(speed: float) -> None:
    spec = AsteriskSpec(speed_mps=speed, stroke_length_m=0.02, accel_mps2=0.5)
    profile = asterisk(spec)
    assert profile.stroke_count == 8
    slides = [s for s in profile.segments if s.phase is Phase.SLIDE]
    assert len(slides) == 16
    for i, deg in enumerate(ALL_DIRECTIONS_DEG):
        out, back = slides[2 * i], slides[2 * i + 1]
        assert out.stroke_index == back.stroke_index == i
        assert out.direction_rad == pytest.approx(math.radians(deg))
        assert back.direction_rad == pytest.approx(math.radians(deg + 180) % (2 * math.pi))
        moved = _integrate(profile, out.start_s, out.end_s)
        expected = 0.02 * np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
        np.testing.assert_allclose(moved[:2], expected, atol=1e-5)
        np.testing.assert_allclose(moved[2:], 0.0, atol=1e-12)
    np.testing.assert_allclose(_integrate(profile, 0.0, profile.duration_s), 0.0, atol=1e-5)


def test_asterisk_peak_speed_duration_and_bounded_acceleration() -> None:
    spec = AsteriskSpec(
        speed_mps=0.10,
        stroke_length_m=0.05,
        directions_deg=(90.0,),
        accel_mps2=1.0,
        pauses=Pauses(before_s=1.0, turn_s=0.2, between_s=0.5, after_s=0.5),
    )
    profile = asterisk(spec)
    stroke = 0.05 / 0.10 + 0.10 / 1.0
    assert profile.duration_s == pytest.approx(1.0 + stroke + 0.2 + stroke + 0.5)
    t = np.arange(0.0, profile.duration_s, DT)
    twist = profile.sample(t)
    speed = np.linalg.norm(twist[:, :3], axis=1)
    assert speed.max() == pytest.approx(0.10, rel=1e-6)
    assert np.abs(np.diff(speed)).max() / DT <= 1.0 + 1e-6
    assert profile.peak_linear_speed_mps == pytest.approx(0.10)
    assert profile.max_excursion_m == pytest.approx(0.05)
    # +y in the sensor frame during the out stroke.
    out = profile.segments[1]
    assert out.phase is Phase.SLIDE
    mid = profile.sample(out.start_s + out.duration_s / 2)
    np.testing.assert_allclose(mid, [0.0, 0.10, 0.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_short_stroke_is_triangular() -> None:
    duration, peak = trapezoid(0.001, 0.1, 0.5)
    assert peak == pytest.approx(math.sqrt(0.001 * 0.5))
    assert duration == pytest.approx(2 * peak / 0.5)
    profile = asterisk(
        AsteriskSpec(
            speed_mps=0.1,
            stroke_length_m=0.001,
            directions_deg=(0.0,),
            accel_mps2=0.5,
            pauses=Pauses(before_s=0, turn_s=0, between_s=0, after_s=0),
        )
    )
    moved = _integrate(profile, 0.0, profile.segments[0].end_s)
    assert moved[0] == pytest.approx(0.001, rel=1e-3)


def test_pauses_are_static_and_have_no_twist() -> None:
    profile = asterisk(AsteriskSpec(speed_mps=0.05, directions_deg=(0.0, 45.0)))
    statics = [s for s in profile.segments if s.phase is Phase.STATIC]
    # before, turn x2, between, after
    assert len(statics) == 5
    for seg in statics:
        t = np.linspace(seg.start_s + 1e-6, seg.end_s - 1e-6, 50)
        np.testing.assert_array_equal(profile.sample(t), 0.0)
        assert math.isnan(seg.direction_rad)
    assert statics[1].stroke_index == 0  # the turn pause belongs to its stroke
    assert statics[0].stroke_index == -1


def test_pendulum_rotates_about_the_normal_to_each_side_and_back() -> None:
    spec = PendulumSpec(angular_speed_radps=1.0, amplitude_rad=0.4, accel_radps2=5.0)
    profile = pendulum(spec)
    rotations = [s for s in profile.segments if s.phase is Phase.ROTATE]
    assert len(rotations) == 4
    first = _integrate(profile, rotations[0].start_s, rotations[0].end_s)
    np.testing.assert_allclose(first, [0, 0, 0, 0, 0, 0.4], atol=1e-5)
    third = _integrate(profile, rotations[2].start_s, rotations[2].end_s)
    np.testing.assert_allclose(third, [0, 0, 0, 0, 0, -0.4], atol=1e-5)
    np.testing.assert_allclose(_integrate(profile, 0, profile.duration_s), 0.0, atol=1e-5)
    t = np.arange(0.0, profile.duration_s, DT)
    assert np.abs(profile.sample(t)[:, 5]).max() == pytest.approx(1.0)
    assert profile.peak_angular_speed_radps == pytest.approx(1.0)
    assert profile.max_rotation_rad == pytest.approx(0.4)
    assert rotations[0].direction_rad == 0.0
    assert rotations[2].direction_rad == pytest.approx(math.pi)


def test_static_hold_and_dispatch() -> None:
    profile = build_profile(StaticSpec(hold_s=2.5))
    assert profile == static_hold(StaticSpec(hold_s=2.5))
    assert profile.duration_s == 2.5
    assert profile.stroke_count == 0
    np.testing.assert_array_equal(profile.sample([0.0, 1.0, 2.5]), 0.0)
    assert build_profile(AsteriskSpec(speed_mps=0.05)).kind == "asterisk"


def test_sampling_is_vectorised_and_zero_outside() -> None:
    profile = asterisk(AsteriskSpec(speed_mps=0.05))
    grid = np.linspace(-1.0, profile.duration_s + 1, 200).reshape(10, 20)
    assert profile.sample(grid).shape == (10, 20, 6)
    assert profile.index_at(-0.5) == -1
    assert profile.segment_at(profile.duration_s + 1.0) is None
    np.testing.assert_array_equal(profile.sample([-0.5, profile.duration_s + 0.5]), 0.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"speed_mps": 0.0}, "speed_mps must be a positive number"),
        ({"speed_mps": 0.05, "stroke_length_m": -1.0}, "stroke_length_m must be a positive"),
        ({"speed_mps": 0.05, "directions_deg": ()}, "directions_deg must be finite"),
    ],
)
def test_invalid_specs_are_rejected(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ManeuverError, match=message):
        AsteriskSpec(**kwargs)  # type: ignore[arg-type]


def test_profile_segments_must_be_contiguous() -> None:
    a = Segment(phase=Phase.STATIC, start_s=0.0, duration_s=1.0)
    b = Segment(phase=Phase.STATIC, start_s=2.0, duration_s=1.0)
    with pytest.raises(ManeuverError, match="contiguous"):
        Profile("x", (a, b))
