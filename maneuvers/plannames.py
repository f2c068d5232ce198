"""Trial names from a plan's ``output.name`` template, checked to be safe file names.

A template is `str.format` text over a fixed set of fields (``{plan}``, ``{index:03d}``, …). It is
checked before any trial is named: only bare known fields (no ``{plan.attr}`` or ``{index[0]}``),
no nested fields in a format spec, and no width or precision beyond a name's length. Every name
(and the plan's own name, which goes into names and the default directory) is then checked the
way the file system and a shell will see it: not empty, no path separator, control character or
shell glob character, no leading ``-``, at most `MAX_NAME_BYTES` bytes of UTF-8.
"""

from __future__ import annotations

import re
import string
from collections.abc import Collection, Mapping
from typing import Final

from maneuvers.errors import PlanError

#: NAME.mcap.partial stays well under the 255-byte file-name limit of common file systems.
MAX_NAME_BYTES: Final = 200
#: Path separators, and the glob characters a shell would expand in `slipkit info OUT/NAME.mcap`.
_FORBIDDEN: Final = {"/": "a path separator", "\\": "a path separator", "*": "a shell glob character",
                     "?": "a shell glob character", "[": "a shell glob character",
                     "]": "a shell glob character"}  # fmt: skip
_DIGITS: Final = re.compile(r"\d+")


def check_template(template: str, fields: Collection[str], key: str) -> None:
    """Raise `PlanError` unless `template` can be filled from `fields` within a name's length."""
    known = ", ".join(fields)
    try:
        parts = list(string.Formatter().parse(template))
    except ValueError as exc:
        raise PlanError(f"{key}: {template!r} cannot be filled ({exc}); known fields: {known}") from exc
    for _, name, format_spec, conversion in parts:
        if name is None:
            continue
        spec = format_spec or ""
        if name not in fields:
            what = "a positional field" if name == "" or name.isdigit() else f"{{{name}}} is not a field"
            raise PlanError(f"{key}: {template!r} cannot be filled ({what}); known fields: {known}")
        if conversion is not None and conversion not in "rsa":
            raise PlanError(
                f"{key}: {template!r} cannot be filled (conversion !{conversion}); use !r, !s or !a"
            )
        if "{" in spec:
            raise PlanError(f"{key}: {template!r} cannot be filled (a field inside {{{name}:{spec}}})")
        for number in _DIGITS.findall(spec):
            if len(number) > 3 or int(number) > MAX_NAME_BYTES:
                raise PlanError(
                    f"{key}: {template!r} cannot be filled ({{{name}:{spec}}} asks for {number[:12]} "
                    f"characters; a name has at most {MAX_NAME_BYTES} bytes)"
                )


def fill(template: str, fields: Mapping[str, object], key: str) -> str:
    """The template filled in (`check_template` first); `PlanError` for what only filling shows,
    such as ``{force:d}`` on a text field."""
    check_template(template, fields, key)
    try:
        return template.format(**fields)
    except (KeyError, IndexError, ValueError, TypeError, AttributeError) as exc:
        raise PlanError(
            f"{key}: {template!r} cannot be filled ({exc}); known fields: {', '.join(fields)}"
        ) from exc


def name_problem(name: str) -> str | None:
    """Why `name` cannot be a trial's file name (without its `.mcap`), or None if it can."""
    if not name:
        return "it is empty"
    for char in name:
        if char in _FORBIDDEN:
            return f"it contains {char!r}, {_FORBIDDEN[char]}"
        if ord(char) < 0x20 or 0x7F <= ord(char) <= 0x9F:
            return f"it contains the control character {char!r}"
    if name.startswith("-"):
        return "it starts with '-' (commands would read it as an option)"
    size = len(name.encode("utf-8", "surrogatepass"))
    if size > MAX_NAME_BYTES:
        return f"it is {size} bytes long, above the {MAX_NAME_BYTES} a name may have"
    return None


def check_name(name: str, key: str, what: str) -> str:
    """`name`, or `PlanError` naming `key` (``plan.name``) and `what` (``the plan's name``)."""
    problem = name_problem(name)
    if problem is not None:
        shown = name if len(name) <= 60 else name[:57] + "..."
        raise PlanError(f"{key}: {what} {shown!r} cannot be a file name: {problem}")
    return name


def path_problem(path: str) -> str | None:
    """Why a directory setting cannot be a path (NUL, control characters), or None."""
    for char in path:
        if ord(char) < 0x20 or 0x7F <= ord(char) <= 0x9F:
            return f"it contains the control character {char!r}"
    if len(path.encode("utf-8", "surrogatepass")) > 4000:
        return "it is longer than a path may be"
    return None
