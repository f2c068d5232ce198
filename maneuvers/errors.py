"""The maneuvers package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class ManeuverError(Exception):
    """Base of every error raised by the maneuvers package."""


class PlanError(ManeuverError, ValueError):
    """A campaign plan holds a missing, mistyped or out-of-envelope value (names the key)."""


class SafetyError(ManeuverError):
    """A command or a parameter lies outside the safety envelope."""


class ArmConnectionError(ManeuverError, ConnectionError):
    """The arm's control or receive connection could not be opened or was lost."""


class TrialAbortedError(ManeuverError):
    """A trial ended early (force limit, protective stop, lost connection); the campaign stops."""
