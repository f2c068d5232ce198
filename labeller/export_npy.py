"""NumPy arrays per split: uncompressed .npy files, memory-mappable, in one of two layouts.

The default `samples` layout stores every sample once, with an index of where each window starts;
the `windows` layout (`--npy-layout windows`) materialises every window, as slipkit did before.
Windows overlap by W - 1 of their W samples, so the materialised tensor repeats each sample up to
W times: ~600 MB per hour at W = 100 against ~9 MB for the samples once. Read either through
`labeller.windowview.open_split`, which returns the same windows, bit for bit, from both.

Layout under the dataset root (N kept windows of the split, W samples each, M stored samples)::

    npy/trials.json                       trial ids; trial_index.npy indexes this list
    npy/layout.json                       {"format": 1, "layout": "samples"|"windows", "window": W}
    npy/<split>/labels.npy                int8 (N,) 1 slip, 0 no slip (the last sample's label)
    npy/<split>/slip.npy                  float32 (N, 3) [vx m/s, vy m/s, omega rad/s], sensor frame
    npy/<split>/slip_type.npy             int8 (N,) 0 none, 1 translation, 2 rotation, 3 both
    npy/<split>/trial_index.npy           int32 (N,)
    npy/<split>/end_row.npy               int32 (N,) the window's last row in the trial's samples
  samples layout:
    npy/<split>/samples_counts.npy        float32 (M, 6) pressure_zeroed_counts, channels 0..5
    npy/<split>/samples_kpa.npy           float32 (M, 6) pressure_zeroed_kpa (with npy_kpa)
    npy/<split>/window_start.npy          int64 (N,) window k is samples_*[window_start[k]:][:W]
  windows layout:
    npy/<split>/pressure_counts.npy       float32 (N, W, 6) pressure_zeroed_counts, channels 0..5
    npy/<split>/pressure_kpa.npy          float32 (N, W, 6) pressure_zeroed_kpa (with npy_kpa)

The samples arrays hold, trial after trial in trial_index order, only the rows of a trial that
some kept window covers (the union of its windows' rows, in row order): balancing drops windows,
and rows before a segment's first full window or outside contact are never used. A window's rows
are consecutive in its trial and stay consecutive after the unused rows are dropped, so every
window is one slice of the samples array. Load with `numpy.load(path, mmap_mode="r")`. Everything
is streamed to disk per trial, so memory use does not grow with the dataset.
"""

from __future__ import annotations

import json
import queue
import struct
import threading
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Self

import numpy as np
import numpy.typing as npt


class _NpyFile:
    """One .npy file being written: `with` opens it, and closes it (checked) unless the block
    raised, when it is only closed."""

    _file: BinaryIO | None = None

    def open(self) -> Self:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        elif self._file is not None:
            self._file.close()
            self._file = None


class NpyStreamWriter(_NpyFile):
    """Writes a C-order .npy file of known shape in consecutive row batches."""

    def __init__(self, path: Path, shape: tuple[int, ...], dtype: npt.DTypeLike) -> None:
        self.path = path
        self.shape = shape
        self.dtype = np.dtype(dtype)
        self.rows_written = 0
        self._file: BinaryIO | None = None

    def open(self) -> Self:
        """Create the file and write the header."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        header = {
            "descr": np.lib.format.dtype_to_descr(self.dtype),
            "fortran_order": False,
            "shape": self.shape,
        }
        np.lib.format.write_array_header_1_0(self._file, header)
        return self

    def write(self, rows: npt.NDArray[np.generic]) -> None:
        """Append rows (shape (k, *shape[1:]))."""
        if self._file is None:
            raise ValueError(f"{self.path} is not open")
        if rows.shape[1:] != self.shape[1:] or self.rows_written + rows.shape[0] > self.shape[0]:
            raise ValueError(f"{self.path}: batch {rows.shape} does not fit shape {self.shape}")
        if rows.size == 0:  # a trial without windows; memoryview cannot cast an empty shape
            return
        self._file.write(np.ascontiguousarray(rows, dtype=self.dtype).data.cast("B"))
        self.rows_written += rows.shape[0]

    def close(self) -> None:
        """Close; the row count must match the declared shape."""
        if self._file is None:
            return
        self._file.close()
        self._file = None
        if self.rows_written != self.shape[0]:
            raise ValueError(f"{self.path}: wrote {self.rows_written} of {self.shape[0]} rows")


class NpyAppendWriter(_NpyFile):
    """Writes a C-order .npy file whose row count is known only at the end (rows of `tail`).

    The header is written with room for any row count and rewritten, padded to the same length,
    when the file is closed, so rows go straight to disk and are never copied.
    """

    HEADER_BYTES = 128  # magic, version, length, the dict padded with spaces, newline (64-aligned)

    def __init__(self, path: Path, tail: tuple[int, ...], dtype: npt.DTypeLike) -> None:
        self.path = path
        self.tail = tail
        self.dtype = np.dtype(dtype)
        self.rows_written = 0
        self._file: BinaryIO | None = None

    def _header(self, rows: int) -> bytes:
        text = repr(
            {
                "descr": np.lib.format.dtype_to_descr(self.dtype),
                "fortran_order": False,
                "shape": (rows, *self.tail),
            }
        )
        room = self.HEADER_BYTES - len(np.lib.format.magic(1, 0)) - 2 - 1
        if len(text) > room:
            raise ValueError(f"{self.path}: shape {(rows, *self.tail)} does not fit the npy header")
        return np.lib.format.magic(1, 0) + struct.pack("<H", room + 1) + text.ljust(room).encode() + b"\n"

    def open(self) -> Self:
        """Create the file and reserve the header."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        self._file.write(self._header(0))
        return self

    def write(self, rows: npt.NDArray[np.generic]) -> int:
        """Append rows (shape (k, *tail)); returns the index of the first of them."""
        if self._file is None:
            raise ValueError(f"{self.path} is not open")
        if rows.shape[1:] != self.tail:
            raise ValueError(f"{self.path}: batch {rows.shape} does not fit rows of {self.tail}")
        first = self.rows_written
        if rows.size:
            self._file.write(np.ascontiguousarray(rows, dtype=self.dtype).data.cast("B"))
            self.rows_written += rows.shape[0]
        return first

    def close(self) -> None:
        """Write the final header and close."""
        if self._file is None:
            return
        self._file.seek(0)
        self._file.write(self._header(self.rows_written))
        self._file.close()
        self._file = None


def covered_rows(ends: npt.NDArray[np.int64], length: int, rows: int) -> npt.NDArray[np.bool_]:
    """True at every row of a trial (of `rows`) that a window of `length` ending at `ends` covers.

    `ends` are distinct (ascending window ends), so plain fancy increments count each once.
    """
    delta = np.zeros(rows + 1, dtype=np.int64)
    delta[ends - (length - 1)] += 1
    delta[ends + 1] -= 1
    covered: npt.NDArray[np.bool_] = np.cumsum(delta[:-1]) > 0
    return covered


class BackgroundWriter:
    """Appends batches to NpyStreamWriters on one thread, so gathering overlaps disk writes.

    Batches (float32) are filled into a few reused buffers (`take_buffer`): the writer thread hands each
    buffer back once written, so memory stays bounded and no page is faulted in twice. An error on
    the writer thread is raised again by the next `put` or by `close`.
    """

    def __init__(self, shape: tuple[int, ...], buffers: int = 3) -> None:
        self._queue: queue.Queue[tuple[NpyStreamWriter, npt.NDArray[np.generic], int] | None] = queue.Queue()
        self._free: queue.Queue[int] = queue.Queue()
        self._buffers = [np.empty(shape, dtype=np.float32) for _ in range(buffers)]
        for k in range(buffers):
            self._free.put(k)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="npy-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (job := self._queue.get()) is not None:
            writer, rows, buffer = job
            if self._error is None:
                try:
                    writer.write(rows)
                except BaseException as exc:  # handed to the producer thread
                    self._error = exc
            self._free.put(buffer)

    def take_buffer(self) -> tuple[int, npt.NDArray[np.float32]]:
        """A free buffer (its id and array), waiting for the writer thread if none is free."""
        self._raise()
        k = self._free.get()
        return k, self._buffers[k]

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def put(self, writer: NpyStreamWriter, rows: npt.NDArray[np.generic], buffer: int) -> None:
        """Queue `rows` (a view of buffer `buffer`) for `writer`; the buffer returns when written."""
        self._raise()
        self._queue.put((writer, rows, buffer))

    def close(self) -> None:
        """Wait for every queued batch; re-raise a writer error."""
        self._queue.put(None)
        self._thread.join()
        self._raise()


def split_dir(root: Path, split: str) -> Path:
    """The directory of one split's arrays."""
    return root / "npy" / split


LAYOUT_FORMAT = 1


def write_layout(root: Path, layout: str, window: int) -> None:
    """npy/layout.json: which layout the splits use and the window length W."""
    text = json.dumps({"format": LAYOUT_FORMAT, "layout": layout, "window": window}, indent=2) + "\n"
    (root / "npy").mkdir(parents=True, exist_ok=True)
    (root / "npy" / "layout.json").write_text(text, encoding="utf-8")


def save_array(path: Path, array: npt.NDArray[np.generic]) -> None:
    """np.save without pickling (deterministic bytes)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, array, allow_pickle=False)
