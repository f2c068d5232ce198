"""Teaching a surface's start pose into a plan file, the rest of the file left as it was.

`set_start_pose` writes ``start_pose = [x, y, z, rx, ry, rz]`` (m, rad) on one surface wherever
the plan lists it: the top-level ``surfaces`` and each ``[[maneuvers]]`` entry's own. A surface
given as a plain string becomes an inline table ``{name = "planar", start_pose = [...]}``; a
table keeps its other keys. tomlkit keeps every comment, blank line and layout around the edit.

The edited text is validated by the plan loader itself (`maneuvers.plan.parse_plan`) before the
file is replaced, so a pose outside the plan's workspace (or any other mistake) is refused with the
loader's `PlanError` and the file is left untouched. The file is replaced atomically (a temporary
file in its folder, fsync'd, then renamed over it), keeping its permissions.

``[rig] start_pose`` is never touched: a surface's start pose overrides it (`Plan.start_pose`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import stat
import tempfile
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import tomlkit
import tomlkit.exceptions
from tomlkit.items import InlineTable

from maneuvers.arm import Vector6
from maneuvers.errors import PlanError
from maneuvers.plan import Plan, parse_plan
from recorder.configfile import ConfigFileError, read_toml
from recorder.rigfile import RigFile

__all__ = [
    "POSE_DECIMALS",
    "check_plan_text",
    "rounded_pose",
    "set_start_pose",
    "surface_names",
    "with_start_pose",
]

log = logging.getLogger(__name__)

#: Decimals written: micrometres and microradians, well below the arm's repeatability (0.1 mm).
POSE_DECIMALS = 6


def rounded_pose(pose: Sequence[float]) -> Vector6:
    """The pose as written into the plan: each value rounded to `POSE_DECIMALS` (no ``-0.0``)."""
    if len(pose) != 6:
        raise PlanError(f"start_pose: expected 6 numbers [x y z rx ry rz] (m, rad), got {len(pose)}")
    # + 0.0 turns -0.0 into 0.0: a rounded -1e-9 would otherwise be written as "-0.0"
    v = [round(float(x), POSE_DECIMALS) + 0.0 for x in pose]
    return (v[0], v[1], v[2], v[3], v[4], v[5])


def surface_names(plan_path: Path | str) -> tuple[str, ...]:
    """The surfaces a plan file lists (top-level first, then the maneuvers' own), each once."""
    return _names(_parse(_read(Path(plan_path)), Path(plan_path)))


def with_start_pose(text: str, surface: str, pose: Sequence[float], *, source: str = "plan") -> str:
    """`text` (a plan file's) with `surface`'s start pose set to `pose` (rounded) wherever the
    surface is listed; everything else byte for byte as it was. Not validated: see
    `set_start_pose`. `PlanError` if the plan does not list `surface`."""
    doc = _parse(text, source)
    values = rounded_pose(pose)
    found = 0
    for array in _surface_arrays(doc):
        for i, item in enumerate(array):
            if _name(item) == surface:
                _set(array, i, item, surface, values)
                found += 1
    if not found:
        listed = ", ".join(_names(doc)) or "none"
        raise PlanError(f"plan.surfaces: the plan lists no surface {surface!r}; its surfaces: {listed}")
    return tomlkit.dumps(doc)


def set_start_pose(plan_path: Path, surface: str, pose: Vector6, *, rig_file: RigFile | None = None) -> Path:
    """Write `surface`'s start pose into the plan file at `plan_path` and return its path.

    The edited plan must load (with `rig_file`'s values under its ``[rig]``, as `slipkit run
    --rig` would): otherwise `PlanError` with the loader's message, and the file is unchanged."""
    path = Path(plan_path)
    edited = with_start_pose(_read(path), surface, pose, source=str(path))
    check_plan_text(edited, path, rig_file=rig_file)
    _replace(path, edited)
    log.info("taught %s: start_pose = %s in %s", surface, list(rounded_pose(pose)), path)
    return path


def check_plan_text(text: str, path: Path, *, rig_file: RigFile | None = None) -> Plan:
    """`text` validated as if it were the plan file at `path` (its name and folder count)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # tomlkit wrote what tomllib cannot read: refuse it
        raise PlanError(f"{path}: the edited plan is not valid TOML: {exc}") from exc
    return parse_plan(data, default_name=path.stem, source=str(path), base_dir=path.parent, rig_file=rig_file)


# ---- reading the document ------------------------------------------------------------------------


def _read(path: Path) -> str:
    """The plan file's text, exactly (line endings included), with the loader's bounds and errors."""
    try:
        read_toml(path, "plan")  # a regular file, size-bounded, valid TOML: the loader's messages
        return path.read_bytes().decode("utf-8")
    except ConfigFileError as exc:
        raise PlanError(str(exc)) from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{path}: cannot read the plan file: {exc}") from exc


def _parse(text: str, source: object = "plan") -> tomlkit.TOMLDocument:
    try:
        return tomlkit.parse(text)
    except tomlkit.exceptions.TOMLKitError as exc:
        raise PlanError(f"{source}: not valid TOML: {exc}") from exc


def _surface_arrays(doc: tomlkit.TOMLDocument) -> Iterator[Any]:
    """The top-level ``surfaces`` and each maneuver entry's own (as the loader reads them)."""
    top = doc.get("surfaces")
    if isinstance(top, list):
        yield top
    entries = doc.get("maneuvers")
    for entry in entries if isinstance(entries, list) else []:
        own = entry.get("surfaces") if isinstance(entry, dict) else None
        if isinstance(own, list):
            yield own


def _name(item: object) -> str | None:
    if isinstance(item, str):
        return str(item)
    if isinstance(item, dict):
        name = item.get("name")
        return str(name) if isinstance(name, str) else None
    return None


def _names(doc: tomlkit.TOMLDocument) -> tuple[str, ...]:
    names = (_name(item) for array in _surface_arrays(doc) for item in array)
    return tuple(dict.fromkeys(n for n in names if n is not None))


# ---- editing -------------------------------------------------------------------------------------


def _set(array: Any, index: int, item: object, surface: str, pose: Vector6) -> None:
    """Give the surface at `array[index]` the start pose; a plain name becomes an inline table."""
    value = tomlkit.array()
    value.extend(pose)
    if isinstance(item, dict):  # an inline table, or a [[surfaces]] table: keep its other keys
        item["start_pose"] = value
        return
    table: InlineTable = tomlkit.inline_table()
    table["name"] = surface
    table["start_pose"] = value
    array[index] = table  # tomlkit keeps the item's comment and the array's layout


def _replace(path: Path, text: str) -> None:
    """Replace the file's contents atomically, keeping its permissions (and a symlink: its target
    is replaced, not the link)."""
    target = Path(os.path.realpath(path))
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
        fd, temp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise PlanError(f"{path}: cannot write the plan file: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(text.encode("utf-8"))
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        os.replace(temp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise PlanError(f"{path}: cannot write the plan file: {exc.strerror or exc}") from exc
    _sync_folder(target.parent)


def _sync_folder(folder: Path) -> None:
    """Make the rename durable (best effort: not every file system lets a folder be fsync'd)."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        log.debug("fsync of %s failed: %s", folder, exc)
    finally:
        os.close(fd)
