"""The viewer package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class ViewerError(Exception):
    """Base of every error raised by the viewer package."""


class TrialInputError(ViewerError, ValueError):
    """A path given to the viewer is not a readable slipkit trial (missing, not MCAP, no metadata)."""


class ViewerConnectionError(ViewerError, ConnectionError):
    """A viewer could not be spawned or served (port in use, no viewer binary)."""
