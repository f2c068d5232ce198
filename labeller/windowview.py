"""One split's windows from a dataset's npy export, memory-mapped, without copying (plain NumPy).

`open_split(dataset, "train")` reads either npy layout (labeller.export_npy): the samples layout,
where a window is a slice of the samples array (a view, nothing copied), or the materialised
(N, W, 6) windows of older datasets and `--npy-layout windows`. Both give the same windows.

    view = open_split(Path("dataset"), "train")
    window, label = view[0]            # float32 (W, 6) read-only view, int
    batch = view.windows(np.arange(64))  # float32 (64, W, 6), gathered
    view.labels, view.trial_index, view.end_row, view.trial_ids

It is a map-style dataset (`__len__`, `__getitem__`) that PyTorch's DataLoader takes as is; it
pickles as its paths, so DataLoader worker processes map the files again instead of receiving
their bytes. A window is read-only (the files are mapped read-only); copy it to modify it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import numpy.typing as npt

from labeller.errors import DatasetFileError, DatasetSplitError, LabelConfigError
from labeller.export_npy import LAYOUT_FORMAT

Pressure = Literal["counts", "kpa"]
F32 = npt.NDArray[np.float32]
CHANNELS = 6
#: Per-window arrays: name -> (dtype, shape after N).
_PER_WINDOW: dict[str, tuple[type[np.generic], tuple[int, ...]]] = {
    "labels": (np.int8, ()),
    "slip": (np.float32, (3,)),
    "slip_type": (np.int8, ()),
    "trial_index": (np.int32, ()),
    "end_row": (np.int32, ()),
}


@dataclass(frozen=True)
class _Layout:
    materialised: bool
    window: int


def _load(path: Path, missing: str = "the npy export is incomplete") -> npt.NDArray[Any]:
    """A read-only memory map of a .npy file, as a plain ndarray view (the map is its base)."""
    if not path.is_file():
        raise DatasetFileError(f"{path} is missing; {missing}")
    try:
        return np.asarray(np.load(path, mmap_mode="r", allow_pickle=False))
    except (ValueError, OSError, EOFError) as exc:
        raise DatasetFileError(f"{path} is not a readable .npy file ({exc})") from exc


def _map(
    path: Path, dtype: type[np.generic], tail: tuple[int, ...], missing: str = "the npy export is incomplete"
) -> npt.NDArray[Any]:
    """`_load`, checked for the expected dtype and shape after the first axis."""
    array = _load(path, missing)
    if array.dtype != np.dtype(dtype) or array.shape[1:] != tail:
        shape = "(N" + "".join(f", {t}" for t in tail) + ("," if not tail else "") + ")"
        raise DatasetFileError(
            f"{path} holds {array.dtype.name} {array.shape}, not {np.dtype(dtype).name} {shape}"
        )
    return array


def _map_tensor(path: Path, missing: str) -> F32:
    array = _load(path, missing)
    if array.dtype != np.float32 or array.ndim != 3 or array.shape[2] != CHANNELS or array.shape[1] < 1:
        raise DatasetFileError(f"{path} holds {array.dtype.name} {array.shape}, not float32 (N, W, 6)")
    return cast(F32, array)


def _layout(npy: Path) -> _Layout:
    path = npy / "layout.json"
    if not path.is_file():
        # Datasets exported before issue 16 have only the materialised layout and no layout.json.
        return _Layout(materialised=True, window=0)
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        layout, window, fmt = raw["layout"], raw["window"], raw["format"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DatasetFileError(f"{path} is not a layout description ({exc})") from exc
    if fmt != LAYOUT_FORMAT or layout not in ("samples", "windows"):
        raise DatasetFileError(f"{path}: unknown npy layout {layout!r} (format {fmt!r})")
    if not isinstance(window, int) or window < 1:
        raise DatasetFileError(f"{path}: window must be a positive number of samples, got {window!r}")
    return _Layout(materialised=layout == "windows", window=window)


def _trial_ids(npy: Path) -> list[str]:
    path = npy / "trials.json"
    try:
        ids = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise DatasetFileError(f"{path} is missing or not JSON ({exc})") from exc
    if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
        raise DatasetFileError(f"{path} must be a list of trial ids")
    return cast(list[str], ids)


class WindowView:
    """The windows of one split: `len`, `view[i] -> (window, label)`, `windows(index)`."""

    def __init__(self, dataset: Path, split: str, pressure: Pressure = "counts") -> None:
        if pressure not in ("counts", "kpa"):
            raise LabelConfigError(f"pressure must be 'counts' or 'kpa', got {pressure!r}")
        self.dataset = dataset
        self.split = split
        self.pressure: Pressure = pressure
        npy = dataset / "npy"
        folder = npy / split
        if not folder.is_dir():
            present = sorted(p.name for p in npy.iterdir() if p.is_dir()) if npy.is_dir() else []
            where = f"its npy splits are {', '.join(present)}" if present else "it has no npy export"
            raise DatasetSplitError(f"{dataset} has no {split!r} split ({where})")
        layout = _layout(npy)
        self.trial_ids: list[str] = _trial_ids(npy)
        columns = {name: _map(folder / f"{name}.npy", *spec) for name, spec in _PER_WINDOW.items()}
        self.labels: npt.NDArray[np.int8] = columns["labels"]
        self.slip: F32 = columns["slip"]
        self.slip_type: npt.NDArray[np.int8] = columns["slip_type"]
        self.trial_index: npt.NDArray[np.int32] = columns["trial_index"]
        self.end_row: npt.NDArray[np.int32] = columns["end_row"]
        n = len(self.labels)
        self._tensor: F32 | None = None
        self._samples: F32 | None = None
        self.window_start: npt.NDArray[np.int64] | None = None  # samples layout only
        missing = (
            "export with --npy-kpa for kPa windows" if pressure == "kpa" else "the npy export is incomplete"
        )
        if layout.materialised:
            path = folder / f"pressure_{pressure}.npy"
            self._tensor = _map_tensor(path, missing)
            width = self._tensor.shape[1]
            if layout.window and width != layout.window:
                raise DatasetFileError(f"{path} holds windows of {width} samples, not {layout.window}")
            self.window: int = width
            stored = len(self._tensor)
        else:
            path = folder / f"samples_{pressure}.npy"
            self._samples = _map(path, np.float32, (CHANNELS,), missing)
            self.window_start = _map(folder / "window_start.npy", np.int64, ())
            self.window = layout.window
            stored = len(self.window_start)
            if stored and (
                int(self.window_start.min()) < 0
                or int(self.window_start.max()) + self.window > len(self._samples)
            ):
                raise DatasetFileError(
                    f"{folder}/window_start.npy points outside the {len(self._samples)} stored samples"
                )
        lengths = {name: len(a) for name, a in columns.items()} | {"pressure": stored}
        if len(set(lengths.values())) != 1:
            listed = ", ".join(f"{name} {k}" for name, k in lengths.items())
            raise DatasetFileError(f"{folder}: the arrays disagree on the number of windows ({listed})")
        if n and int(self.trial_index.max()) >= len(self.trial_ids):
            raise DatasetFileError(f"{folder}/trial_index.npy points past the trials in npy/trials.json")
        self._offsets = np.arange(self.window, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, i: int) -> tuple[F32, int]:
        """Window i (float32 (W, 6), read-only, no copy) and its label (1 slip, 0 no slip)."""
        n = len(self.labels)
        k = int(i)
        if not -n <= k < n:
            raise IndexError(f"window {i} of a split with {n} windows")
        k %= n
        if self._tensor is not None:
            return self._tensor[k], int(self.labels[k])
        assert self._samples is not None and self.window_start is not None
        start = int(self.window_start[k])
        return self._samples[start : start + self.window], int(self.labels[k])

    def windows(self, index: slice | int | npt.ArrayLike) -> F32:
        """The windows at `index` (a slice, an int or an array of ints) as float32 (B, W, 6)."""
        if self._tensor is not None:
            picked = self._tensor[index] if isinstance(index, slice) else self._tensor[np.atleast_1d(index)]
            return picked
        assert self._samples is not None and self.window_start is not None
        starts = (
            self.window_start[index] if isinstance(index, slice) else self.window_start[np.atleast_1d(index)]
        )
        gathered: F32 = self._samples[starts[:, None] + self._offsets[None, :]]
        return gathered

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled as its paths: a worker process maps the files itself instead of receiving them.
        return (WindowView, (self.dataset, self.split, self.pressure))

    def __repr__(self) -> str:
        layout = "windows" if self._tensor is not None else "samples"
        where = f"{str(self.dataset)!r}, {self.split!r}"
        return f"WindowView({where}: {len(self)} windows of {self.window}, {layout} layout)"


def open_split(dataset: Path, split: str, *, pressure: Pressure = "counts") -> WindowView:
    """The windows of `split` (train, val, test) of the dataset exported to `dataset`.

    `pressure="kpa"` reads the zeroed kPa (exported with `--npy-kpa`) instead of zeroed counts.
    DatasetSplitError if the split is not there; DatasetFileError if its files are malformed.
    """
    return WindowView(Path(dataset), split, pressure)
