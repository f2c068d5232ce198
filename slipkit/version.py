"""The installed slipkit version and the git revision of the checkout, if any."""

from __future__ import annotations

import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

try:
    __version__ = version("slipkit")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"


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
