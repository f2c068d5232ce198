"""Creating output files beside user data: exclusively, never through a symbolic link.

A path such as `NAME.mcap.recovering` or `NAME.mcap.partial` sits in a directory the user (or
someone else) can write; a symlink planted there must not redirect our write onto its target, and
a file already there must not be truncated. `O_CREAT | O_EXCL` fails on any existing entry,
symlinks included (POSIX: with O_EXCL a symlink is not followed); `O_NOFOLLOW` says so explicitly.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

from schemas.errors import TrialExistsError

_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def create_new(path: Path, hint: str = "") -> BinaryIO:
    """Open a new file for writing; TrialExistsError (ending with `hint`) if anything is at `path`."""
    try:
        fd = os.open(path, _FLAGS, 0o666)  # less the umask, as open() would
    except FileExistsError as exc:
        kind = "a symbolic link" if path.is_symlink() else "a directory" if path.is_dir() else "a file"
        raise TrialExistsError(
            f"{path} already exists ({kind}); refusing to write through or over it"
            + (f"; {hint}" if hint else "")
        ) from exc
    return os.fdopen(fd, "wb")


def exists(path: Path) -> bool:
    """Whether anything is at `path`, a dangling symbolic link included."""
    return os.path.lexists(path)
