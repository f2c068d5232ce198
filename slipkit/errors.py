"""Errors of the command line itself (bad arguments that no package validates)."""

from __future__ import annotations


class CliError(Exception):
    """A usage error reported as `error: …` with exit code `exit_code`."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code
