"""Column builders for `rr.send_columns`: the two timelines, scalar series and taxel tensors.

Everything here turns whole numpy arrays into Rerun columns at once; nothing loops per sample.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa  # type: ignore[import-untyped]  # no stubs or py.typed
import rerun as rr

from viewer.entities import HOST_TIME, SAMPLE

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

TAXEL_DIMS = ("row", "column")


def time_columns(host_time_ns: I64, sample: I64) -> list[rr.TimeColumn]:
    """The host-time (timestamp) and sample-index (sequence) timelines of n rows."""
    stamps = np.asarray(host_time_ns, dtype=np.int64).astype("datetime64[ns]")
    return [
        rr.TimeColumn(HOST_TIME, timestamp=stamps),
        rr.TimeColumn(SAMPLE, sequence=np.asarray(sample, dtype=np.int64)),
    ]


def scalar_columns(values: F64) -> Any:
    """`Scalars` columns of an (n,) or (n, k) array: one row per sample, k series per row."""
    array = np.asarray(values, dtype=np.float64)
    width = 1 if array.ndim == 1 else array.shape[1]
    return rr.Scalars.columns(scalars=array.reshape(-1)).partition(np.full(array.shape[0], width))


def state_columns(states: npt.NDArray[np.str_]) -> Any:
    """`StateChange` columns, one state string per row."""
    return rr.StateChange.columns(state=[str(s) for s in states])


class _ArrowBatch:
    """The `as_arrow_array` interface `rr.ComponentColumn` reads."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


@cache
def _tensor_type() -> pa.StructType:
    """The Arrow type of `Tensor:data`, taken from a one-sample tensor built by rerun itself."""
    probe = rr.Tensor(np.zeros((2, 3), dtype=np.float32), dim_names=TAXEL_DIMS)
    descriptor = rr.Tensor.descriptor_data()
    for batch in probe.as_component_batches():
        if batch.component_descriptor() == descriptor:
            data_type: pa.StructType = batch.as_arrow_array().type
            return data_type
    raise RuntimeError("rerun's Tensor archetype has no data component")  # pragma: no cover


def _offsets(rows: int, width: int) -> pa.Array:
    return pa.array(np.arange(0, rows * width + 1, width, dtype=np.int32))


def tensor_column(images: npt.NDArray[np.float32]) -> rr.ComponentColumn:
    """One `Tensor:data` per row of an (n, h, w) float32 stack, built as a single Arrow array.

    rerun 0.41's `Tensor.columns` takes one tensor per call ("Tensors do not support batches"), so
    the batch is assembled here: shape and names lists, and a dense union whose F32 member holds
    every image's pixels.
    """
    stack = np.ascontiguousarray(images, dtype=np.float32)
    rows, height, width = stack.shape
    data_type = _tensor_type()
    shape = pa.ListArray.from_arrays(
        _offsets(rows, 2),
        pa.array(np.tile(np.array([height, width], dtype=np.uint64), rows)),
        type=data_type.field("shape").type,
    )
    names = pa.ListArray.from_arrays(
        _offsets(rows, 2), pa.array(list(TAXEL_DIMS) * rows), type=data_type.field("names").type
    )
    union: pa.DenseUnionType = data_type.field("buffer").type
    members = [union.field(i) for i in range(union.num_fields)]
    f32 = [m.name for m in members].index("F32")
    children = [pa.nulls(0, type=m.type) for m in members]
    children[f32] = pa.ListArray.from_arrays(
        _offsets(rows, height * width), pa.array(stack.reshape(-1)), type=members[f32].type
    )
    type_ids = pa.array(np.full(rows, union.type_codes[f32], dtype=np.int8))
    value_offsets = pa.array(np.arange(rows, dtype=np.int32))
    buffer = pa.Array.from_buffers(
        union, rows, [None, type_ids.buffers()[1], value_offsets.buffers()[1]], children=children
    )
    tensors = pa.StructArray.from_arrays([shape, names, buffer], fields=list(data_type))
    return rr.ComponentColumn(rr.Tensor.descriptor_data(), _ArrowBatch(tensors))
