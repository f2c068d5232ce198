"""Trial files named on the command line as paths or fsspec URLs, as local files to read."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from schemas.remote import fetch, is_url, local_path


def local_files(names: Sequence[str]) -> list[Path]:
    """Each name as a local path; a URL (s3://…) is downloaded into the cache first (schemas.remote)."""
    return [fetch(name) if is_url(name) else local_path(name) for name in names]
