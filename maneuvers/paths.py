"""Timed velocity profiles of the fingertip in its own (sensor) frame.

The sensor frame is the TCP frame: its z axis is the fingertip's outward normal (toward the
surface), x and y span the contact plane. A profile is a sequence of segments, each a static pause,
a straight slide or a rotation about the normal, with a trapezoidal speed (bounded acceleration).
Every stroke goes out and comes back, so each profile ends where it started. Profiles say nothing
about the normal motion: the force regulator adds that.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maneuvers.errors import ManeuverError
from schemas.vocabulary import Phase

#: Stroke directions in the sensor frame, degrees from +x toward +y.
PRIMARY_DIRECTIONS_DEG: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
OBLIQUE_DIRECTIONS_DEG: tuple[float, ...] = (45.0, 135.0, 225.0, 315.0)
ALL_DIRECTIONS_DEG: tuple[float, ...] = tuple(sorted(PRIMARY_DIRECTIONS_DEG + OBLIQUE_DIRECTIONS_DEG))

Twist = tuple[float, float, float, float, float, float]


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ManeuverError(f"{name} must be a positive number, got {value!r}.")


def _non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ManeuverError(f"{name} must be zero or positive, got {value!r}.")


@dataclass(frozen=True, kw_only=True)
class Segment:
    """One piece of a profile: the twist is `speed(t) * axis`, with a trapezoidal `speed`.

    `amount` is the distance [m] (slide) or angle [rad] (rotate) travelled, 0 for a pause; `peak`
    and `accel` are in m/s, m/s² or rad/s, rad/s². `direction_rad` is the motion direction in the
    sensor frame (slides: angle from +x toward +y; rotations: 0 for positive ω about the normal,
    π for negative); NaN during pauses. `stroke_index` is -1 outside strokes.
    """

    phase: Phase
    start_s: float
    duration_s: float
    axis: Twist = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    amount: float = 0.0
    peak: float = 0.0
    accel: float = 0.0
    stroke_index: int = -1
    direction_rad: float = math.nan

    @property
    def end_s(self) -> float:
        """Profile time at which the segment ends."""
        return self.start_s + self.duration_s

    def speed(self, t_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scalar speed along `axis` at profile times `t_s` (0 outside the segment)."""
        if self.peak == 0.0:
            return np.zeros_like(t_s)
        tau = t_s - self.start_s
        ramp = np.minimum(self.accel * tau, self.accel * (self.duration_s - tau))
        inside = (tau >= 0) & (tau <= self.duration_s)
        return np.where(inside, np.clip(np.minimum(ramp, self.peak), 0.0, None), 0.0)


@dataclass(frozen=True)
class Profile:
    """A timed sequence of segments starting at t = 0, contiguous and ordered."""

    kind: str
    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise ManeuverError("A profile needs at least one segment.")
        t = 0.0
        for seg in self.segments:
            if not math.isclose(seg.start_s, t, abs_tol=1e-9):
                raise ManeuverError(f"Profile segments must be contiguous: one starts at {seg.start_s} s.")
            t = seg.end_s

    @property
    def duration_s(self) -> float:
        """Total length of the profile."""
        return self.segments[-1].end_s

    @property
    def stroke_count(self) -> int:
        """Number of strokes (out-and-back pairs)."""
        return len({s.stroke_index for s in self.segments if s.stroke_index >= 0})

    @property
    def peak_linear_speed_mps(self) -> float:
        """Highest tangential speed commanded."""
        return max((s.peak for s in self.segments if s.phase is Phase.SLIDE), default=0.0)

    @property
    def peak_angular_speed_radps(self) -> float:
        """Highest angular speed about the normal commanded."""
        return max((s.peak for s in self.segments if s.phase is Phase.ROTATE), default=0.0)

    @property
    def peak_linear_accel_mps2(self) -> float:
        """Highest tangential acceleration commanded."""
        return max((s.accel for s in self.segments if s.phase is Phase.SLIDE), default=0.0)

    @property
    def peak_angular_accel_radps2(self) -> float:
        """Highest angular acceleration about the normal commanded."""
        return max((s.accel for s in self.segments if s.phase is Phase.ROTATE), default=0.0)

    @property
    def max_excursion_m(self) -> float:
        """Farthest the contact point moves from its start (strokes return to it)."""
        return max((s.amount for s in self.segments if s.phase is Phase.SLIDE), default=0.0)

    @property
    def max_rotation_rad(self) -> float:
        """Largest rotation away from the start orientation."""
        return max((s.amount for s in self.segments if s.phase is Phase.ROTATE), default=0.0)

    def index_at(self, t_s: ArrayLike) -> NDArray[np.int64]:
        """Segment index at each time; -1 before 0 or after the end."""
        t = np.asarray(t_s, dtype=np.float64)
        starts = np.array([s.start_s for s in self.segments])
        idx = np.searchsorted(starts, t, side="right") - 1
        outside = (t < 0) | (t > self.duration_s)
        return np.where(outside, -1, idx).astype(np.int64)

    def segment_at(self, t_s: float) -> Segment | None:
        """The segment active at time `t_s`, or None outside the profile."""
        i = int(self.index_at(t_s))
        return self.segments[i] if i >= 0 else None

    def sample(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Commanded sensor-frame twists [vx vy vz wx wy wz] at times `t_s`: shape (..., 6)."""
        t = np.asarray(t_s, dtype=np.float64)
        flat = t.reshape(-1)
        out = np.zeros((flat.size, 6))
        idx = self.index_at(flat)
        for i, seg in enumerate(self.segments):
            if seg.peak == 0.0:
                continue
            mask = idx == i
            if mask.any():
                out[mask] = seg.speed(flat[mask])[:, None] * np.asarray(seg.axis)[None, :]
        return out.reshape((*t.shape, 6))


def trapezoid(amount: float, peak: float, accel: float) -> tuple[float, float]:
    """Duration and reached peak speed of a rest-to-rest move of `amount` (triangular if short)."""
    if amount <= peak * peak / accel:
        reached = math.sqrt(amount * accel)
        return 2.0 * reached / accel, reached
    return amount / peak + peak / accel, peak


@dataclass(frozen=True, kw_only=True)
class Pauses:
    """Static holds of a stroke maneuver [s]."""

    before_s: float = 1.0  # in contact, before the first stroke
    turn_s: float = 0.3  # at the far end of each stroke, between out and back
    between_s: float = 0.5  # back at the start, between strokes
    after_s: float = 1.0  # after the last stroke

    def __post_init__(self) -> None:
        for name in ("before_s", "turn_s", "between_s", "after_s"):
            _non_negative(f"pauses.{name}", getattr(self, name))


@dataclass(frozen=True, kw_only=True)
class AsteriskSpec:
    """Straight out-and-back strokes in the given sensor-frame directions."""

    speed_mps: float
    stroke_length_m: float = 0.02
    directions_deg: tuple[float, ...] = ALL_DIRECTIONS_DEG
    accel_mps2: float = 0.5
    pauses: Pauses = Pauses()

    def __post_init__(self) -> None:
        _positive("speed_mps", self.speed_mps)
        _positive("stroke_length_m", self.stroke_length_m)
        _positive("accel_mps2", self.accel_mps2)
        if not self.directions_deg or not all(math.isfinite(d) for d in self.directions_deg):
            raise ManeuverError(f"directions_deg must be finite angles, got {self.directions_deg!r}.")


@dataclass(frozen=True, kw_only=True)
class PendulumSpec:
    """Rotation about the normal through the contact point: to +amplitude and back, then to -."""

    angular_speed_radps: float = 1.0
    amplitude_rad: float = 0.5
    swings: int = 1
    accel_radps2: float = 5.0
    pauses: Pauses = Pauses()

    def __post_init__(self) -> None:
        _positive("angular_speed_radps", self.angular_speed_radps)
        _positive("amplitude_rad", self.amplitude_rad)
        _positive("accel_radps2", self.accel_radps2)
        if self.swings < 1:
            raise ManeuverError(f"swings must be at least 1, got {self.swings}.")


@dataclass(frozen=True, kw_only=True)
class StaticSpec:
    """Hold still in contact."""

    hold_s: float = 3.0

    def __post_init__(self) -> None:
        _positive("hold_s", self.hold_s)


ManeuverSpec = AsteriskSpec | PendulumSpec | StaticSpec


class _Builder:
    """Appends contiguous segments."""

    def __init__(self) -> None:
        self.segments: list[Segment] = []
        self.t_s = 0.0

    def pause(self, duration_s: float, stroke_index: int = -1) -> None:
        if duration_s > 0:
            self._add(
                Segment(
                    phase=Phase.STATIC,
                    start_s=self.t_s,
                    duration_s=duration_s,
                    stroke_index=stroke_index,
                )
            )

    def move(
        self,
        phase: Phase,
        axis: Twist,
        *,
        amount: float,
        peak: float,
        accel: float,
        stroke_index: int,
        direction_rad: float,
    ) -> None:
        duration, reached = trapezoid(amount, peak, accel)
        self._add(
            Segment(
                phase=phase,
                start_s=self.t_s,
                duration_s=duration,
                axis=axis,
                amount=amount,
                peak=reached,
                accel=accel,
                stroke_index=stroke_index,
                direction_rad=direction_rad % (2 * math.pi),
            )
        )

    def _add(self, seg: Segment) -> None:
        self.segments.append(seg)
        self.t_s = seg.end_s


def _strokes(
    kind: str,
    phase: Phase,
    axes: Sequence[tuple[Twist, float]],
    *,
    amount: float,
    peak: float,
    accel: float,
    pauses: Pauses,
) -> Profile:
    """Out-and-back strokes along each (unit axis, direction) with the pauses between them."""
    b = _Builder()
    b.pause(pauses.before_s)
    for i, (axis, direction) in enumerate(axes):
        if i:
            b.pause(pauses.between_s)
        back: Twist = (-axis[0], -axis[1], -axis[2], -axis[3], -axis[4], -axis[5])
        b.move(
            phase,
            axis,
            amount=amount,
            peak=peak,
            accel=accel,
            stroke_index=i,
            direction_rad=direction,
        )
        b.pause(pauses.turn_s, stroke_index=i)
        b.move(
            phase,
            back,
            amount=amount,
            peak=peak,
            accel=accel,
            stroke_index=i,
            direction_rad=direction + math.pi,
        )
    b.pause(pauses.after_s)
    return Profile(kind, tuple(b.segments))


def asterisk(spec: AsteriskSpec) -> Profile:
    """Straight strokes in the sensor frame, each out by `stroke_length_m` and back."""
    axes: list[tuple[Twist, float]] = []
    for deg in spec.directions_deg:
        rad = math.radians(deg)
        axes.append(((math.cos(rad), math.sin(rad), 0.0, 0.0, 0.0, 0.0), rad))
    return _strokes(
        "asterisk",
        Phase.SLIDE,
        axes,
        amount=spec.stroke_length_m,
        peak=spec.speed_mps,
        accel=spec.accel_mps2,
        pauses=spec.pauses,
    )


def pendulum(spec: PendulumSpec) -> Profile:
    """Rotations about the normal: 0 → +A → 0, then 0 → -A → 0, `swings` times."""
    plus: Twist = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    minus: Twist = (0.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    axes = [(plus, 0.0), (minus, math.pi)] * spec.swings
    return _strokes(
        "pendulum",
        Phase.ROTATE,
        axes,
        amount=spec.amplitude_rad,
        peak=spec.angular_speed_radps,
        accel=spec.accel_radps2,
        pauses=spec.pauses,
    )


def static_hold(spec: StaticSpec) -> Profile:
    """A single static hold."""
    return Profile("static", (Segment(phase=Phase.STATIC, start_s=0.0, duration_s=spec.hold_s),))


def build_profile(spec: ManeuverSpec) -> Profile:
    """The profile of any maneuver spec."""
    if isinstance(spec, AsteriskSpec):
        return asterisk(spec)
    if isinstance(spec, PendulumSpec):
        return pendulum(spec)
    return static_hold(spec)
