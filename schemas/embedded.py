"""The message definitions a trial file carries, and today's columns from data of another layout.

Every channel's schema record holds the `ros2msg` text of its type as the writer knew it, so data
is decoded by that text, never by today's `.msg` files alone: a file from an older slipkit whose
SyncSample had two fields in another order must not have its kPa read as counts. When the text is
today's schema (the usual case), or defines the same fields in the same order, today's shared
typestore and its vectorised decoder apply. Otherwise the file's own definitions build a private
typestore that decodes its messages, and `to_current` maps the columns by field name onto today's
(a field today's type has but the file lacks is refused, never filled in).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import polars as pl
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from schemas.codec import POLARS
from schemas.errors import SchemaMismatchError, TrialFormatError
from schemas.layout import ARRAY, BASE, NAME, SEQUENCE, TIME_TYPES
from schemas.types import schema_text, typestore

log = logging.getLogger(__name__)

SCHEMA_ENCODING = "ros2msg"
_REGISTER_LOCK = threading.Lock()  # rosbags registers generated code under one module name


@dataclass(frozen=True)
class Definition:
    """How to decode one channel: the typestore holding the file's definition of its type."""

    typename: str
    store: Typestore
    current: bool  # the file's definition has today's fields in today's order (today's store)
    known: bool  # today's typestore has this type (so today's columns exist to map onto)


def definition(typename: str, encoding: str, data: bytes) -> Definition:
    """The definition a channel's schema record embeds; TrialFormatError when it is unusable."""
    return _definition(typename, encoding, bytes(data))


@lru_cache(maxsize=64)
def _definition(typename: str, encoding: str, data: bytes) -> Definition:
    today = typestore()
    known = typename in today.fielddefs
    if encoding != SCHEMA_ENCODING:
        raise TrialFormatError(f"{typename}: schema encoding {encoding!r}, not {SCHEMA_ENCODING}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrialFormatError(f"{typename}: the embedded message definition is not UTF-8") from exc
    if not text.strip():
        raise TrialFormatError(f"{typename}: the file carries no message definition for it")
    if known and text == schema_text(typename):
        return Definition(typename, today, current=True, known=True)
    store = get_typestore(Stores.EMPTY)
    try:
        with _REGISTER_LOCK:
            store.register(get_types_from_msg(text, typename))
    except Exception as exc:  # rosbags' parser and code generator raise assorted errors on bad text
        brief = " ".join(str(exc).split())  # one line: the parser quotes the whole text
        brief = brief if len(brief) <= 100 else brief[:97] + "..."
        raise TrialFormatError(f"{typename}: unreadable embedded message definition ({brief})") from exc
    missing = _undefined(store, typename)
    if missing:
        raise TrialFormatError(
            f"{typename}: the embedded message definition lacks the type(s) {', '.join(sorted(missing))}"
        )
    if known and _layout(store, typename) == _layout(today, typename):
        return Definition(typename, today, current=True, known=True)
    log.info("%s: decoding by the file's own definition (it differs from today's)", typename)
    return Definition(typename, store, current=False, known=known)


def _undefined(store: Typestore, typename: str) -> set[str]:
    missing: set[str] = set()
    pending, seen = [typename], set()
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        if name not in store.fielddefs:
            missing.add(name)
            continue
        fields: Any = store.fielddefs[name][1]
        pending.extend(_references(fields))
    return missing


def _references(fields: Any) -> list[str]:
    out: list[str] = []
    for _, (kind, detail) in fields:
        if kind == NAME:
            out.append(detail)
        elif kind in (ARRAY, SEQUENCE) and detail[0][0] == NAME:
            out.append(detail[0][1])
    return out


def _layout(store: Typestore, typename: str) -> list[tuple[str, Any]]:
    """Every field of the type and its dependencies, in order (the CDR layout, comments aside)."""
    out: list[tuple[str, Any]] = []
    fields: Any = store.fielddefs[typename][1]
    for name, (kind, detail) in fields:
        out.append((name, (kind, detail)))
        if kind == NAME and detail not in TIME_TYPES:
            out.append((name, _layout(store, detail)))
        elif kind in (ARRAY, SEQUENCE) and detail[0][0] == NAME:
            out.append((name, _layout(store, detail[0][1])))
    return out


# -- today's columns ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Column:
    name: str
    kind: str  # "scalar", "array" (name_0 .. name_{size-1}), "sequence" or "object"
    dtype: pl.DataType | None
    size: int = 0


def _columns(store: Typestore, typename: str, prefix: str = "") -> list[_Column]:
    """The columns `schemas.codec` makes of the definition of `typename` in `store`."""
    out: list[_Column] = []
    fields: Any = store.fielddefs[typename][1]
    for name, (kind, detail) in fields:
        full = f"{prefix}{name}"
        if kind == NAME:
            if detail in TIME_TYPES:
                out.append(_Column(full + "_ns", "scalar", pl.Int64()))
            else:
                out += _columns(store, detail, full + "_")
        elif kind == BASE:
            prim = detail[0]
            out.append(_Column(full, "scalar", pl.String() if prim == "string" else POLARS[prim]))
        else:
            (elem_kind, elem), count = detail
            if elem_kind != BASE or elem[0] == "string":
                out.append(_Column(full, "object", None))
            elif kind == ARRAY:
                out.append(_Column(full, "array", POLARS[elem[0]], count))
            else:
                out.append(_Column(full, "sequence", POLARS[elem[0]]))
    return out


def to_current(columns: dict[str, pl.Series], typename: str) -> dict[str, pl.Series]:
    """Columns decoded by a file's own definition, as today's columns of `typename` (by name).

    Raises SchemaMismatchError naming the fields today's type has that the file's lacks (or holds
    as another kind of value); fields only the file has are dropped.
    """
    out: dict[str, pl.Series] = {}
    missing: list[str] = []
    for column in _columns(typestore(), typename):
        if column.kind == "array":
            names = [f"{column.name}_{i}" for i in range(column.size)]
        elif column.kind == "sequence":
            names = _sequence_names(columns, column.name)
        else:
            names = [column.name]
        if not names or any(n not in columns for n in names):
            missing.append(column.name)
            continue
        for name in names:
            converted = _convert(columns[name], column)
            if converted is None:
                missing.append(f"{column.name} (as {columns[name].dtype})")
                break
            out[name] = converted
    if missing:
        raise SchemaMismatchError(f"lacks today's field(s) {', '.join(missing)}")
    dropped = sorted(set(columns) - set(out))
    if dropped:
        log.info("%s: fields only the file's definition has, not read: %s", typename, ", ".join(dropped))
    return out


def missing_fields(found: Definition) -> list[str]:
    """Today's fields of the type that the file's definition lacks (or holds as another kind of
    value), found from the definitions alone: [] when `to_current` can map its columns."""
    if found.current or not found.known:
        return []
    have = {c.name: c for c in _columns(found.store, found.typename)}
    missing = []
    for column in _columns(typestore(), found.typename):
        other = have.get(column.name)
        if other is None or not _compatible(other, column):
            missing.append(column.name)
    return missing


def _compatible(have: _Column, want: _Column) -> bool:
    if want.kind == "object" or (have.kind, have.size) == (want.kind, want.size) == ("sequence", 0):
        return True
    if (have.kind, have.size) != (want.kind, want.size) or have.dtype is None or want.dtype is None:
        return False
    return have.dtype == want.dtype or (have.dtype.is_numeric() and want.dtype.is_numeric())


def _sequence_names(columns: dict[str, pl.Series], name: str) -> list[str]:
    if name in columns:
        return [name]
    found, i = [], 0
    while f"{name}_{i}" in columns:
        found.append(f"{name}_{i}")
        i += 1
    return found


def _convert(series: pl.Series, column: _Column) -> pl.Series | None:
    """`series` as today's dtype: numbers to numbers, strings and booleans as themselves."""
    want = column.dtype
    if want is None:  # arrays of strings or messages: Python objects, no dtype to match
        return series
    if isinstance(series.dtype, pl.List):
        want = pl.List(want)
        if column.kind != "sequence" or not series.dtype.inner.is_numeric():
            return None
    if series.dtype == want:
        return series
    numeric = isinstance(want, pl.List) or (want.is_numeric() and series.dtype.is_numeric())
    if not numeric:
        return None
    try:
        return series.cast(want, strict=True)
    except pl.exceptions.InvalidOperationError:
        return None
