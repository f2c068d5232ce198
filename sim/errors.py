"""The sim package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error raised by the simulated rig."""


class SimConfigError(SimError, ValueError):
    """A simulated-rig setting is invalid (unknown surface, non-loopback host, bad rate)."""


class SimStartError(SimError, ConnectionError):
    """The rig process could not be started or did not become ready."""


class SimConnectionError(SimError, ConnectionError):
    """A client could not reach (or lost) a port of the simulated rig."""
