"""The schemas package's errors: one base, each subclassing the built-in it resembles."""

from __future__ import annotations


class TrialError(Exception):
    """Base of every error raised by the trial-file layer."""


class TrialFormatError(TrialError, ValueError):
    """The file is not a readable MCAP file, or is damaged beyond what the reader accepts."""


class NotATrialError(TrialError, ValueError):
    """A readable MCAP file that is not a slipkit trial (another profile, no trial metadata)."""


class TrialExistsError(TrialError, FileExistsError):
    """Refusing to overwrite an existing trial."""


class MetadataError(TrialError, ValueError):
    """A metadata record is missing a field or holds an invalid value."""


class SchemaMismatchError(TrialError, TypeError):
    """A message does not match the type registered for its topic."""


class ExportError(TrialError, OSError):
    """A trial cannot be written as a ROS 2 bag."""


class RemoteError(TrialError, OSError):
    """A store named by URL cannot be reached, listed, read or written (schemas.remote)."""
