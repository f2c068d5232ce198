"""A campaign plan's typed TOML reads: `recorder.tomltable` raising `PlanError`, and the plan's own
value kinds (poses, device URLs, bounds).

`plan_table` wraps the parsed document; its sub-tables, `dataclass_from` and every read below name
the key path in their errors and suggest the closest known key for a typo.
"""

from __future__ import annotations

from typing import Any

from maneuvers.arm import Vector6
from maneuvers.errors import ManeuverError, PlanError
from recorder import tomltable
from recorder.tomltable import Table, dataclass_from, fmt

__all__ = [
    "Table",
    "at_most",
    "boolean",
    "convert",
    "dataclass_from",
    "fmt",
    "number",
    "plan_table",
    "pose",
    "positive",
    "url",
]


def plan_table(data: object, path: str) -> Table:
    """A plan table: errors are `PlanError`s, and so are the maneuvers' own validation errors."""
    return Table(data, path, error=PlanError, wraps=(ManeuverError,))


def number(value: object, key: str, unit: str) -> float:
    return tomltable.number(value, key, unit, PlanError)


def convert(value: object, hint: Any, key: str) -> Any:
    return tomltable.convert(value, hint, key, PlanError)


def boolean(table: Table, key: str, default: bool) -> bool:
    return table.boolean(key, default)


def positive(value: float, key: str, unit: str) -> float:
    if value <= 0:
        raise PlanError(f"{key}: {value:g} {unit} must be positive".replace("  ", " "))
    return value


def at_most(value: float, key: str, unit: str, ceiling: float, what: str) -> float:
    """`value` unless it exceeds `ceiling` (a hard bound, named `what` in the error)."""
    if value > ceiling:
        raise PlanError(f"{key}: {value:g} {unit} exceeds {what} {ceiling:g} {unit}".replace("  ", " "))
    return value


def url(table: Table, key: str, default: str, scheme: str, example: str) -> str:
    """A device URL whose scheme must be `scheme` (e.g. ``ur://``)."""
    value = table.string(key, default)
    if not value.startswith(scheme) or len(value) == len(scheme):
        raise PlanError(f"{table.key(key)}: {value!r} is not a {scheme} URL (e.g. {example!r})")
    return value


def pose(value: object, key: str) -> Vector6:
    if not isinstance(value, list) or len(value) != 6:
        raise PlanError(f"{key}: expected 6 numbers [x y z rx ry rz] (m, rad), got {fmt(value)}")
    p = [number(v, f"{key}[{i}]", "") for i, v in enumerate(value)]
    return (p[0], p[1], p[2], p[3], p[4], p[5])
