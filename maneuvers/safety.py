"""The safety envelope checked on every control cycle: force, workspace, speeds, stops, link.

Pure checks over an `ArmState` and a commanded base-frame twist. The executor acts on what they
return: a force-limit breach stops and retracts in the same cycle; a protective stop or a lost
connection ends the maneuver (the control interface is never asked to reconnect). The limits
themselves (`SafetyLimits`, one model for plans and rig files) live in `recorder.limits`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, IntFlag

import numpy as np
from numpy.typing import NDArray

from maneuvers.arm import ArmState, normal_force_n
from maneuvers.errors import SafetyError
from recorder.limits import STALE_CEILING_S, SafetyLimits

__all__ = [
    "STALE_CEILING_S",
    "STOPPED_BITS",
    "SafetyEnvelope",
    "SafetyLimits",
    "SafetyStatus",
    "Violation",
    "ViolationKind",
]


class SafetyStatus(IntFlag):
    """`safety_status_bits` (UR RTDE guide, output fields)."""

    NORMAL_MODE = 1 << 0
    REDUCED_MODE = 1 << 1
    PROTECTIVE_STOPPED = 1 << 2
    RECOVERY_MODE = 1 << 3
    SAFEGUARD_STOPPED = 1 << 4
    SYSTEM_EMERGENCY_STOPPED = 1 << 5
    ROBOT_EMERGENCY_STOPPED = 1 << 6
    EMERGENCY_STOPPED = 1 << 7
    VIOLATION = 1 << 8
    FAULT = 1 << 9
    STOPPED_DUE_TO_SAFETY = 1 << 10


#: Any of these bits means the controller has stopped the arm: the maneuver cannot go on.
STOPPED_BITS = (
    SafetyStatus.PROTECTIVE_STOPPED
    | SafetyStatus.SAFEGUARD_STOPPED
    | SafetyStatus.SYSTEM_EMERGENCY_STOPPED
    | SafetyStatus.ROBOT_EMERGENCY_STOPPED
    | SafetyStatus.EMERGENCY_STOPPED
    | SafetyStatus.VIOLATION
    | SafetyStatus.FAULT
    | SafetyStatus.STOPPED_DUE_TO_SAFETY
)


class ViolationKind(Enum):
    """Why the envelope stopped a maneuver."""

    FORCE_LIMIT = "force_limit"
    WORKSPACE = "workspace"
    PROTECTIVE_STOP = "protective_stop"
    CONNECTION_LOST = "connection_lost"


@dataclass(frozen=True)
class Violation:
    """One breach of the envelope, with a message a user can act on."""

    kind: ViolationKind
    message: str


class SafetyEnvelope:
    """Checks each state and each command against the limits."""

    def __init__(self, limits: SafetyLimits, control_period_s: float) -> None:
        self.limits = limits
        self.period_s = control_period_s
        self.scaled_commands = 0
        self._last_controller_s: float | None = None
        self._last_change_ns: int | None = None

    def check_state(self, state: ArmState) -> Violation | None:
        """Stops, link, force and workspace, in that order of precedence."""
        lim = self.limits
        if not state.connected:
            return Violation(
                ViolationKind.CONNECTION_LOST, "The connection to the arm's controller was lost."
            )
        if self._stale(state):
            return Violation(
                ViolationKind.CONNECTION_LOST,
                f"The controller sent no new state for {lim.stale_after_s:.3f} s.",
            )
        stopped = SafetyStatus(state.safety_status_bits & STOPPED_BITS)
        if stopped:
            names = ", ".join(b.name or "" for b in SafetyStatus if b in stopped).lower()
            return Violation(ViolationKind.PROTECTIVE_STOP, f"The controller stopped the arm ({names}).")
        force = normal_force_n(state.tcp_pose, state.tcp_force)
        if force > lim.max_force_n:
            return Violation(
                ViolationKind.FORCE_LIMIT,
                f"The normal force {force:.2f} N exceeds the limit {lim.max_force_n} N.",
            )
        where = lim.outside(state.tcp_pose[:3])
        if where is not None:
            return Violation(ViolationKind.WORKSPACE, f"The TCP left the workspace: {where}.")
        return None

    def _stale(self, state: ArmState) -> bool:
        if state.controller_time_s != self._last_controller_s:
            self._last_controller_s = state.controller_time_s
            self._last_change_ns = state.stamp_ns
            return False
        assert self._last_change_ns is not None
        return (state.stamp_ns - self._last_change_ns) * 1e-9 > self.limits.stale_after_s

    def limit_twist(
        self, twist: NDArray[np.float64], position_m: Sequence[float]
    ) -> tuple[NDArray[np.float64], Violation | None]:
        """The twist scaled into the speed limits, and a violation if one cycle of it would
        leave the workspace."""
        lim = self.limits
        out = np.array(twist, dtype=np.float64)
        limits = ((slice(0, 3), lim.max_speed_mps), (slice(3, 6), lim.max_angular_speed_radps))
        for part, limit in limits:
            norm = float(np.linalg.norm(out[part]))
            if norm > limit:
                out[part] *= limit / norm
                self.scaled_commands += 1
        ahead = np.asarray(position_m[:3], dtype=np.float64) + out[:3] * self.period_s
        where = lim.outside(ahead.tolist())
        if where is not None:
            return out, Violation(
                ViolationKind.WORKSPACE,
                f"The command would take the TCP out of the workspace: {where}.",
            )
        return out, None

    def check_pose(self, pose: Sequence[float], what: str) -> None:
        """Raise if a move target lies outside the workspace."""
        where = self.limits.outside(pose[:3])
        if where is not None:
            raise SafetyError(f"The {what} lies outside the workspace: {where}.")
