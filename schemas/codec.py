"""Trial columns from CDR messages: a vectorised path over `schemas.layout` and a generic fallback.

Both produce the same columns (see `schemas.frames`): nested fields joined with `_`, a
`builtin_interfaces/Time` as one `<name>_ns` Int64, fixed or uniform-length numeric arrays
flattened as `<name>_<i>`. The vectorised path reads every message through the fixed layout of
the first (`schemas.layout.FixedLayout`, string and sequence lengths included): no Python work per
message. `encode_columns` goes the other way, from columns of those names to messages.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
from rosbags.typesys.store import Typestore

from schemas.layout import (
    BASE,
    NAME,
    NANOSEC,
    SEC,
    TIME_TYPES,
    FixedLayout,
    Leaf,
    NotFixedLayout,
    Records,
    Rows,
)
from schemas.types import typestore

#: polars dtype of each ROS primitive
POLARS: dict[str, pl.DataType] = {
    "bool": pl.Boolean(), "byte": pl.Int8(), "octet": pl.UInt8(), "char": pl.UInt8(),
    "uint8": pl.UInt8(), "int8": pl.Int8(), "uint16": pl.UInt16(), "int16": pl.Int16(),
    "uint32": pl.UInt32(), "int32": pl.Int32(), "uint64": pl.UInt64(), "int64": pl.Int64(),
    "float32": pl.Float32(), "float64": pl.Float64(),
}  # fmt: skip


def column_name(leaf: Leaf) -> str:
    """The column (or, for an array, the column prefix) a leaf of a layout becomes."""
    name = leaf.path.replace(".", "_")
    return f"{name}_ns" if leaf.kind == "time" else name


# -- vectorised path ------------------------------------------------------------------------------


def decode_rows(
    typename: str, rows: npt.NDArray[np.uint8], store: Typestore | None = None
) -> dict[str, pl.Series]:
    """Columns of an (n, length) array of messages, by the definitions in `store` (default:
    today's); NotFixedLayout when they do not share the first message's layout."""
    if rows.ndim != 2 or rows.shape[0] == 0:
        raise NotFixedLayout("no messages")
    layout = FixedLayout.of(typename, rows[0].tobytes(), store)
    return fixed_columns(layout, layout.records(rows))


def fixed_columns(layout: FixedLayout, records: Records) -> dict[str, pl.Series]:
    """The columns of records decoded through `layout`."""
    if layout.composite:
        raise NotFixedLayout(f"{layout.composite[0]}: an array of strings or messages")
    n = records.shape[0]
    columns: dict[str, pl.Series] = {}
    for leaf in layout.leaves:
        name = column_name(leaf)
        if leaf.kind == "time":
            stamp = records[leaf.path]
            ns = stamp[SEC].astype(np.int64) * 1_000_000_000 + stamp[NANOSEC].astype(np.int64)
            columns[name] = pl.Series(name, ns, pl.Int64)
        elif leaf.kind == "string":
            columns[name] = _strings(name, records[leaf.path] if leaf.nbytes else None, n)
        elif leaf.count is None:
            columns[name] = pl.Series(name, records[leaf.path], POLARS[leaf.type])
        elif leaf.count:
            values = records[leaf.path]
            for i in range(leaf.count):
                columns[f"{name}_{i}"] = pl.Series(f"{name}_{i}", values[:, i], POLARS[leaf.type])
    return columns


def _strings(name: str, raw: npt.NDArray[np.bytes_] | None, n: int) -> pl.Series:
    if raw is None or n == 0 or bool((raw == raw[0]).all()):  # the usual case: one frame_id
        value = "" if raw is None or n == 0 else bytes(raw[0]).decode("utf-8", "replace")
        return pl.Series(name, [value] if n else [], pl.String).extend_constant(value, max(n - 1, 0))
    return pl.Series(name, np.char.decode(raw, "utf-8", "replace"), pl.String)


def encode_columns(
    typename: str, template: bytes, columns: Mapping[str, Any], store: Typestore | None = None
) -> Rows:
    """n messages like `template` with the given columns (n values each; an array as one (n, k)
    column under its own name); the fields not given keep the template's values."""
    layout = FixedLayout.of(typename, template, store)
    by_column = {column_name(leaf): leaf.path for leaf in layout.leaves if leaf.kind != "string"}
    unknown = set(columns) - by_column.keys()
    if unknown:
        raise ValueError(f"{typename} has no number or time column {', '.join(sorted(unknown))}")
    n = len(next(iter(columns.values()))) if columns else 0
    return layout.encode({by_column[name]: value for name, value in columns.items()}, n, partial=True)


# -- generic path -------------------------------------------------------------------------------


class _GenericColumns:
    """Accumulates flattened message values column by column."""

    def __init__(self, typename: str, store: Typestore) -> None:
        self.typename = typename
        self.store = store
        self.values: dict[str, list[Any]] = {}
        self.kinds: dict[str, tuple[str, pl.DataType | None]] = {}

    def add(self, message: object) -> None:
        self._walk(self.typename, message, "")

    def _put(self, name: str, kind: str, dtype: pl.DataType | None, value: Any) -> None:
        if name not in self.values:
            self.values[name] = []
            self.kinds[name] = (kind, dtype)
        self.values[name].append(value)

    def _walk(self, typename: str, message: object, prefix: str) -> None:
        fields: Any = self.store.fielddefs[typename][1]
        for name, (kind, detail) in fields:
            full = f"{prefix}{name}"
            value = getattr(message, name)
            if kind == NAME:
                if detail in TIME_TYPES:
                    self._put(
                        full + "_ns",
                        "scalar",
                        pl.Int64(),
                        value.sec * 1_000_000_000 + value.nanosec,
                    )
                else:
                    self._walk(detail, value, full + "_")
            elif kind == BASE:
                prim = detail[0]
                dtype = pl.String() if prim == "string" else POLARS[prim]
                self._put(full, "scalar", dtype, value)
            else:
                (elem_kind, elem), _ = detail
                if elem_kind == BASE and elem[0] != "string":
                    self._put(full, "array", POLARS[elem[0]], np.asarray(value))
                else:
                    self._put(
                        full,
                        "object",
                        None,
                        [_to_python(self.store, elem_kind, elem, v) for v in value],
                    )

    def columns(self) -> dict[str, pl.Series]:
        out: dict[str, pl.Series] = {}
        for name, values in self.values.items():
            kind, dtype = self.kinds[name]
            if kind == "scalar":
                out[name] = pl.Series(name, values, dtype)
            elif kind == "array":
                assert dtype is not None
                lengths = {len(v) for v in values}
                if len(lengths) == 1:
                    stacked = np.stack(values) if values else np.empty((0, 0))
                    for i in range(stacked.shape[1]):
                        out[f"{name}_{i}"] = pl.Series(f"{name}_{i}", stacked[:, i], dtype)
                else:
                    out[name] = pl.Series(name, [v.tolist() for v in values], pl.List(dtype))
            else:
                out[name] = pl.Series(name, values)
        return out


def _to_python(store: Typestore, kind: int, detail: Any, value: Any) -> Any:
    if kind == BASE:
        return value
    if kind == NAME:
        if detail in TIME_TYPES:
            return value.sec * 1_000_000_000 + value.nanosec
        fields: Any = store.fielddefs[detail][1]
        return {n: _to_python(store, k, d, getattr(value, n)) for n, (k, d) in fields}
    (elem_kind, elem), _ = detail
    return [_to_python(store, elem_kind, elem, v) for v in value]


def decode_generic(
    typename: str, messages: list[object], store: Typestore | None = None
) -> dict[str, pl.Series]:
    """Columns from deserialised messages (the per-message fallback), by the definitions in
    `store` (default: today's)."""
    columns = _GenericColumns(typename, store or typestore())
    for message in messages:
        columns.add(message)
    return columns.columns()
