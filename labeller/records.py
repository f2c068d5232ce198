"""Type checks of a trial's metadata records, before their values reach polars or the card.

A record is JSON per field, so a file can hold `trial_id = {"a": 1}` where a name belongs; the
dataclass does not check every type, and such a value would only fail deep in the labeller (an
unhashable key, a polars literal). Checked here against the dataclass's own annotations.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

from schemas.metadata import MetadataRecord

_SHOWN = 40  # characters of a bad value quoted in a message


def _matches(value: object, hint: Any) -> bool:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, arg) for arg in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return isinstance(value, tuple) and all(_matches(v, args[0]) for v in value)
        return isinstance(value, tuple)
    if origin is dict:
        key, item = typing.get_args(hint)
        return isinstance(value, dict) and all(
            _matches(k, key) and _matches(v, item) for k, v in value.items()
        )
    return True  # Any, nested dataclasses: validated by the record itself


def _kind(hint: Any) -> str:
    text = str(hint).replace("typing.", "").replace("NoneType", "None")
    return text.removeprefix("<class '").removesuffix("'>")


def record_problem(record: MetadataRecord) -> str | None:
    """Why a metadata record holds a value of the wrong type (`trial.trial_id must be str, got
    dict {'a': 1}`), or None when every field has its declared type."""
    hints = typing.get_type_hints(type(record))
    for f in dataclasses.fields(record):
        value = getattr(record, f.name)
        if not _matches(value, hints[f.name]):
            shown = repr(value)
            shown = shown if len(shown) <= _SHOWN else shown[: _SHOWN - 3] + "..."
            return (
                f"{record.record_name}.{f.name} must be {_kind(hints[f.name])}, "
                f"got {type(value).__name__} {shown}"
            )
    return None
