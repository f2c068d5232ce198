"""Typed reads of a TOML table that name the key path in every error (`plan.forces[2]: ...`).

The one reader of our settings files (rig files, campaign plans). `Table` wraps one table: each
read checks the type, unread keys are reported as typos with the closest known key, and
`dataclass_from` fills a frozen config dataclass from keys named after its fields. Each file
raises its own package's error: a table carries the error class it raises (`RecorderConfigError`
for rig files, the maneuvers' `PlanError` for plans) and the error classes its dataclasses' own
validation raises, which it re-raises with the key path.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any, NoReturn

from recorder.errors import RecorderConfigError
from recorder.limits import LimitError


def fmt(value: object) -> str:
    """A value as shown in an error: strings quoted."""
    return repr(value) if isinstance(value, str) else str(value)


class Table:
    """A TOML table with its key path; every read is type-checked; unread keys are errors."""

    def __init__(
        self,
        data: object,
        path: str,
        *,
        error: type[Exception] = RecorderConfigError,
        wraps: tuple[type[Exception], ...] = (),
    ) -> None:
        self.error = error
        self.wraps: tuple[type[Exception], ...] = (*wraps, RecorderConfigError)
        self.path = path
        if not isinstance(data, dict):
            self.fail(f"{path or 'the file'}: expected a table, got {fmt(data)}")
        self.data: dict[str, Any] = data
        self._used: set[str] = set()

    def fail(self, message: str) -> NoReturn:
        """Raise this table's error class."""
        raise self.error(message)

    def key(self, key: str) -> str:
        """The full path of one of this table's keys."""
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str) -> Any:
        self._used.add(key)
        return self.data.get(key)

    def number(self, key: str, default: float, unit: str = "") -> float:
        value = self.raw(key)
        return default if value is None else number(value, self.key(key), unit, self.error)

    def integer(self, key: str, default: int) -> int:
        value = self.raw(key)
        if value is None:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(f"{self.key(key)}: expected an integer, got {fmt(value)}")
        return value

    def string(self, key: str, default: str) -> str:
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, str):
            self.fail(f"{self.key(key)}: expected a string, got {fmt(value)}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, bool):
            self.fail(f"{self.key(key)}: expected true or false, got {fmt(value)}")
        return value

    def array(self, key: str, default: list[Any]) -> list[Any]:
        value = self.raw(key)
        if value is None:
            return default
        if not isinstance(value, list) or not value:
            self.fail(f"{self.key(key)}: expected a non-empty array, got {fmt(value)}")
        return value

    def numbers(self, key: str, default: list[float], unit: str) -> list[float]:
        values = self.array(key, default)
        return [number(v, f"{self.key(key)}[{i}]", unit, self.error) for i, v in enumerate(values)]

    def vector(self, key: str, size: int, unit: str) -> tuple[float, ...]:
        """Exactly `size` numbers."""
        values = self.numbers(key, [], unit)
        if len(values) != size:
            self.fail(f"{self.key(key)}: expected {size} numbers, got {len(values)}")
        return tuple(values)

    def table(self, key: str) -> Table:
        """A sub-table (empty when absent), reading with this table's errors."""
        return Table(
            self.raw(key) if self.has(key) else {}, self.key(key), error=self.error, wraps=self.wraps
        )

    def finish(self, *extra: str) -> None:
        """Reject keys nobody read (typos), suggesting the closest known key."""
        known = self._used | set(extra)
        for key in self.data:
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f" (known: {', '.join(sorted(known))})"
                self.fail(f"{self.key(key)}: unknown key{hint}")

    def build(self, cls: type[Any], **kwargs: Any) -> Any:
        """`cls(**kwargs)`, its own validation errors re-raised with this table's key path."""
        try:
            return cls(**kwargs)
        except self.wraps as exc:
            if isinstance(exc, LimitError) and exc.field:  # "max_speed_mps: ..." → its key path
                self.fail(f"{self.path}.{exc}" if self.path else str(exc))
            self.fail(f"{self.path}: {exc}" if self.path else str(exc))


def number(value: object, key: str, unit: str, error: type[Exception] = RecorderConfigError) -> float:
    """A finite number (int or float, not bool)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = f"a number ({unit})" if unit else "a number"
        raise error(f"{key}: expected {what}, got {fmt(value)}")
    if not math.isfinite(value):
        raise error(f"{key}: {value} is not a finite number")
    return float(value)


def dataclass_from(cls: type[Any], table: Table, nested: dict[str, Any] | None = None) -> Any:
    """Build a config dataclass from a table whose keys are its field names."""
    kwargs: dict[str, Any] = dict(nested or {})
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in kwargs or not table.has(f.name):
            continue
        kwargs[f.name] = convert(table.raw(f.name), hints[f.name], table.key(f.name), table.error)
    table.finish(*kwargs, *(f.name for f in dataclasses.fields(cls)))
    return table.build(cls, **kwargs)


def convert(value: object, hint: Any, key: str, error: type[Exception] = RecorderConfigError) -> Any:
    """A TOML value as the type `hint` (bool, float, int, str, fixed-size tuple of numbers, optional)."""
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise error(f"{key}: expected true or false, got {fmt(value)}")
        return value
    if hint is float:
        return number(value, key, "", error)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{key}: expected an integer, got {fmt(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise error(f"{key}: expected a string, got {fmt(value)}")
        return value
    if origin is tuple:
        size = len(typing.get_args(hint))
        if not isinstance(value, list) or len(value) != size:
            raise error(f"{key}: expected {size} numbers, got {fmt(value)}")
        return tuple(number(v, f"{key}[{i}]", "", error) for i, v in enumerate(value))
    if origin in (types.UnionType, typing.Union):
        return convert(value, next(a for a in typing.get_args(hint) if a is not type(None)), key, error)
    raise error(f"{key}: cannot be set from a file")
