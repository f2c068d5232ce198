"""The installed slipkit version and the git revision of the checkout, if any."""

from __future__ import annotations

import subprocess
from pathlib import Path

from schemas.version import slipkit_version

__version__ = slipkit_version()


def git_revision() -> str:
    """The checkout's commit (with `-dirty`), or "" outside a git work tree."""
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""
