"""One snapshot of the rig for the console's live panel, from whichever drives the arm: the
jogger between trials, the recording session and the executor during one.

Reading it costs the recording nothing it would notice: `RecordingSession.status` copies
counters and the newest tick's samples (the viewer's live panel reads the same), the executor's
newest cycle is a reference the runner keeps, and the screen asks five times a second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from maneuvers.executor import CycleRecord
from maneuvers.jog import JogStatus
from recorder.session import SessionStatus
from schemas.vocabulary import Phase

NAN = math.nan


@dataclass(frozen=True, kw_only=True)
class LiveView:
    """What the live panel shows (NaN / empty: not known now)."""

    mode: str  # "no rig", "idle", "jogging", "recording", or what the worker is doing
    trial: str = ""
    elapsed_s: float = NAN
    phase: str = ""
    stroke: int = -1
    pose_mm: tuple[float, float, float] = (NAN, NAN, NAN)
    speed_mmps: float = NAN
    omega_radps: float = NAN
    force_n: float = NAN
    target_n: float = NAN
    contact: bool = False
    rates_hz: dict[str, float] = field(default_factory=dict)
    dropped: int = 0
    gaps: int = 0
    skew_ms: float = NAN
    pressures_kpa: tuple[float, ...] = ()  # zeroed, channels 0..5
    detector: str = ""
    note: str = ""  # the jogger's last refusal or stop reason


def from_jog(status: JogStatus, busy: str = "") -> LiveView:
    """Between trials: the jogger's view of the arm."""
    speed = status.tcp_speed
    return LiveView(
        mode=busy or ("jogging" if status.moving else "idle"),
        pose_mm=(status.pose[0] * 1e3, status.pose[1] * 1e3, status.pose[2] * 1e3),
        speed_mmps=math.hypot(speed[0], speed[1], speed[2]) * 1e3,
        omega_radps=math.hypot(speed[3], speed[4], speed[5]),
        force_n=status.normal_force_n,
        contact=status.contact,
        note=status.reason,
    )


def from_recording(
    session: SessionStatus | None, cycle: CycleRecord | None, *, trial: str, busy: str
) -> LiveView:
    """During a trial: the recording's streams and newest samples, the executor's phase."""
    if session is None:
        return _with_cycle(LiveView(mode=busy or "starting", trial=trial), cycle)
    streams = session.streams.values()
    view = LiveView(
        mode=session.state,
        trial=trial,
        elapsed_s=session.elapsed_s,
        rates_hz=dict(session.rates_hz),
        dropped=sum(s.dropped + s.missed for s in streams),
        gaps=sum(s.gaps + s.losses for s in streams),
        detector=_detector(session),
    )
    view = _with_cycle(view, cycle)
    last = session.last
    if last is None or len(last.stamp_ns) == 0:
        return view
    robot = last.robot
    pose, speed = robot.tcp_pose[-1].tolist(), robot.tcp_speed[-1].tolist()
    return replace(
        view,
        pose_mm=(pose[0] * 1e3, pose[1] * 1e3, pose[2] * 1e3),
        speed_mmps=math.hypot(*speed[:3]) * 1e3,
        omega_radps=math.hypot(*speed[3:6]),
        skew_ms=int(robot.skew_ns[-1]) / 1e6,
        pressures_kpa=tuple(float(v) for v in np.asarray(last.pressure_zeroed_kpa[-1])),
    )


def _with_cycle(view: LiveView, cycle: CycleRecord | None) -> LiveView:
    """The executor's phase, stroke and force against its target (the force it regulates on)."""
    if cycle is None:
        return view
    return replace(
        view,
        phase=Phase(cycle.phase).label,
        stroke=cycle.stroke_index,
        force_n=cycle.measured_force_n,
        target_n=cycle.target_force_n,
    )


def _detector(session: SessionStatus) -> str:
    if session.detector is None:
        return ""
    if session.detector_failure is not None:
        return f"stopped: {session.detector_failure}"
    last = session.detector_last
    if last is None or len(last) == 0:
        return "no answer yet"
    slip = bool(last.slip[-1])
    return f"{'SLIP' if slip else 'static'} p {float(last.probability[-1]):.2f}"
