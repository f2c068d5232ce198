"""Reading a TOML settings file (a rig file, a campaign plan) with bounds on what it may be.

Only a regular file is read, and at most `MAX_CONFIG_BYTES` of it: the path is checked with
``stat`` before it is opened, opened non-blocking (a FIFO or a terminal never blocks us), and
checked again on the open descriptor. The parsed document may nest at most `MAX_CONFIG_DEPTH`
tables and arrays (tomllib recurses per level: a deeply nested file would otherwise end in a
RecursionError). Every refusal is one `ConfigFileError` whose message starts with the path.
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any, Final

from recorder.errors import RecorderConfigError

#: No settings file of ours comes near this (the thesis plan is 2 kB).
MAX_CONFIG_BYTES: Final = 1 << 20
#: A plan nests 6 levels deep (plan → maneuvers → entry → surfaces → surface → start_pose).
MAX_CONFIG_DEPTH: Final = 16

_KINDS: Final = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


class ConfigFileError(RecorderConfigError):
    """A settings file is missing, not a regular file, too large, too deep, or not TOML."""


def read_toml(path: Path | str, what: str) -> dict[str, Any]:
    """The parsed TOML document at `path`; `what` ("plan", "rig") names the file in messages."""
    p = Path(path)
    text = _read_text(p, what)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(f"{p}: not valid TOML: {exc}") from exc
    except RecursionError as exc:  # tomllib recurses once per nested array or inline table
        raise ConfigFileError(_too_deep(p, what)) from exc
    if _depth(data) > MAX_CONFIG_DEPTH:
        raise ConfigFileError(_too_deep(p, what))
    return data


def _read_text(p: Path, what: str) -> str:
    try:
        _require_regular(p, os.stat(p), what)
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except FileNotFoundError as exc:
        raise ConfigFileError(f"{p}: no such {what} file") from exc
    except OSError as exc:
        raise ConfigFileError(f"{p}: cannot read the {what} file: {exc.strerror or exc}") from exc
    try:
        info = os.fstat(fd)
        _require_regular(p, info, what)  # the path may have been swapped since the stat
        _require_size(p, info.st_size, what, f"{info.st_size} bytes")
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_CONFIG_BYTES:  # the file may grow while we read it
            chunk = os.read(fd, MAX_CONFIG_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        _require_size(p, size, what, "it grew while being read")
    except OSError as exc:
        raise ConfigFileError(f"{p}: cannot read the {what} file: {exc.strerror or exc}") from exc
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigFileError(
            f"{p}: not a {what} file: it is not UTF-8 text (a TOML file): {exc.reason} at byte {exc.start}"
        ) from exc


def _require_regular(p: Path, info: os.stat_result, what: str) -> None:
    if stat.S_ISREG(info.st_mode):
        return
    kind = next((name for test, name in _KINDS if test(info.st_mode)), "not a regular file")
    raise ConfigFileError(f"{p}: is {kind}; a {what} file must be a regular file")


def _require_size(p: Path, size: int, what: str, detail: str) -> None:
    if size > MAX_CONFIG_BYTES:
        raise ConfigFileError(
            f"{p}: larger than the {MAX_CONFIG_BYTES / 2**20:g} MiB a {what} file may be ({detail}); "
            "is it the right file?"
        )


def _too_deep(p: Path, what: str) -> str:
    return f"{p}: tables and arrays nest more than {MAX_CONFIG_DEPTH} levels deep; a {what} file nests a few"


def _depth(data: object) -> int:
    """How deeply tables and arrays nest (the document itself is level 1), without recursion."""
    deepest = 0
    stack: list[tuple[object, int]] = [(data, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            children: list[object] = list(item.values())
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, level)
        if level > MAX_CONFIG_DEPTH:
            break
        stack.extend((child, level + 1) for child in children)
    return deepest
