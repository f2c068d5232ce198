"""The installed slipkit version, for the metadata every writer records."""

from __future__ import annotations

from functools import cache
from importlib.metadata import PackageNotFoundError, version

#: What a source tree that was never installed reports.
UNKNOWN_VERSION = "0.0.0+unknown"


@cache  # the distribution cannot change under a running process; the lookup reads files
def slipkit_version() -> str:
    """The installed slipkit distribution's version (UNKNOWN_VERSION when not installed)."""
    try:
        return version("slipkit")
    except PackageNotFoundError:
        return UNKNOWN_VERSION
