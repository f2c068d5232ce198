"""Typed reads of a TOML table that name the key path in every error (`plan.forces[2]: ...`).

`Table` wraps one table: each read checks the type, unread keys are reported as typos with the
closest known key, and `dataclass_from` fills a frozen config dataclass from keys named after
its fields.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any

from maneuvers.arm import Vector6
from maneuvers.errors import ManeuverError, PlanError


def fmt(value: object) -> str:
    """A value as shown in an error: strings quoted."""
    return repr(value) if isinstance(value, str) else str(value)


class Table:
    """A TOML table with its key path; every read is type-checked; unread keys are errors."""

    def __init__(self, data: object, path: str) -> None:
        if not isinstance(data, dict):
            raise PlanError(f"{path}: expected a table, got {fmt(data)}")
        self.data: dict[str, Any] = data
        self.path = path
        self._used: set[str] = set()

    def key(self, key: str) -> str:
        """The full path of one of this table's keys."""
        return f"{self.path}.{key}"

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str) -> Any:
        self._used.add(key)
        return self.data.get(key)

    def number(self, key: str, default: float, unit: str = "") -> float:
        value = self.raw(key)
        return default if value is None else number(value, self.key(key), unit)

    def integer(self, key: str, default: int) -> int:
        value = self.raw(key)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise PlanError(f"{self.key(key)}: expected an integer, got {fmt(value)}")
        return value

    def string(self, key: str, default: str) -> str:
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, str):
            raise PlanError(f"{self.key(key)}: expected a string, got {fmt(value)}")
        return value

    def array(self, key: str, default: list[Any]) -> list[Any]:
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, list) or not value:
            raise PlanError(f"{self.key(key)}: expected a non-empty array, got {fmt(value)}")
        return value

    def numbers(self, key: str, default: list[float], unit: str) -> list[float]:
        values = self.array(key, default)
        return [number(v, f"{self.key(key)}[{i}]", unit) for i, v in enumerate(values)]

    def table(self, key: str) -> Table:
        return Table(self.raw(key) if self.has(key) else {}, self.key(key))

    def finish(self, *extra: str) -> None:
        """Reject keys nobody read (typos), suggesting the closest known key."""
        known = self._used | set(extra)
        for key in self.data:
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise PlanError(f"{self.key(key)}: unknown key{hint}")


def number(value: object, key: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = f"a number ({unit})" if unit else "a number"
        raise PlanError(f"{key}: expected {what}, got {fmt(value)}")
    if not math.isfinite(value):
        raise PlanError(f"{key}: {value} is not a finite number")
    return float(value)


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


def dataclass_from(cls: type[Any], table: Table, nested: dict[str, Any] | None = None) -> Any:
    """Build a config dataclass from a table whose keys are its field names."""
    kwargs: dict[str, Any] = dict(nested or {})
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in kwargs or not table.has(f.name):
            continue
        kwargs[f.name] = convert(table.raw(f.name), hints[f.name], table.key(f.name))
    table.finish(*kwargs, *(f.name for f in dataclasses.fields(cls)))
    try:
        return cls(**kwargs)
    except ManeuverError as exc:
        raise PlanError(f"{table.path}: {exc}") from exc


def convert(value: object, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise PlanError(f"{key}: expected true or false, got {fmt(value)}")
        return value
    if hint is float:
        return number(value, key, "")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PlanError(f"{key}: expected an integer, got {fmt(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise PlanError(f"{key}: expected a string, got {fmt(value)}")
        return value
    if origin is tuple:
        size = len(typing.get_args(hint))
        if not isinstance(value, list) or len(value) != size:
            raise PlanError(f"{key}: expected {size} numbers, got {fmt(value)}")
        return tuple(number(v, f"{key}[{i}]", "") for i, v in enumerate(value))
    if origin in (types.UnionType, typing.Union):
        return convert(value, next(a for a in typing.get_args(hint) if a is not type(None)), key)
    raise PlanError(f"{key}: cannot be set from a plan")


def boolean(table: Table, key: str, default: bool) -> bool:
    value = table.raw(key)
    if value is None:
        return default
    if not isinstance(value, bool):
        raise PlanError(f"{table.key(key)}: expected true or false, got {fmt(value)}")
    return value


def pose(value: object, key: str) -> Vector6:
    if not isinstance(value, list) or len(value) != 6:
        raise PlanError(f"{key}: expected 6 numbers [x y z rx ry rz] (m, rad), got {fmt(value)}")
    p = [number(v, f"{key}[{i}]", "") for i, v in enumerate(value)]
    return (p[0], p[1], p[2], p[3], p[4], p[5])
