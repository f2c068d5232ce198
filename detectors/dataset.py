"""Reading a dataset's windows for training and evaluation: the one place detectors open an export.

Windows come through the labeller's window view (`labeller.windowview.open_split`), which reads
either NumPy layout (samples stored once with a window index, or materialised windows) memory-
mapped; nothing is read into memory until a caller asks for a batch.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from detectors.base import N_CHANNELS
from detectors.errors import DatasetError

if TYPE_CHECKING:  # the labeller (and polars with it) loads only once a dataset is opened
    from labeller.windowview import WindowView

F32 = npt.NDArray[np.float32]
DEFAULT_RATE_HZ = 100.0


@dataclass(frozen=True)
class SplitWindows:
    """The windows and labels of one split (memory-mapped; `windows` copies a batch out)."""

    dataset: Path
    split: str
    view: WindowView

    def __len__(self) -> int:
        return len(self.view)

    @property
    def labels(self) -> npt.NDArray[np.int8]:
        return np.asarray(self.view.labels, dtype=np.int8)

    @property
    def window(self) -> int:
        return self.view.window

    @property
    def nbytes(self) -> int:
        """The size of the split's windows as one float32 (N, W, 6) tensor."""
        return len(self) * self.window * N_CHANNELS * 4

    def windows(self, index: slice | npt.NDArray[np.intp]) -> F32:
        """A batch (B, W, 6) float32 in memory."""
        return np.ascontiguousarray(self.view.windows(index), dtype=np.float32)

    def __getitem__(self, index: Any) -> F32:
        """`windows`, so a split indexes like the (N, W, 6) tensor it stands for."""
        return self.windows(index)


@dataclass(frozen=True)
class TrainingData:
    """What training reads: the dataset's train and val splits and its frame rate."""

    dataset: Path
    train: SplitWindows
    val: SplitWindows
    rate_hz: float


def open_split(dataset: Path, split: str) -> SplitWindows:
    """The windows of `split` ("train", "val" or "test") of the export in `dataset`."""
    if not dataset.is_dir():
        raise DatasetError(f"{dataset}: no such dataset directory")
    from labeller.errors import LabellerError
    from labeller.windowview import open_split as open_view

    try:
        view = open_view(dataset, split)
    except LabellerError as exc:
        raise DatasetError(str(exc)) from exc
    return SplitWindows(dataset=dataset, split=split, view=view)


def dataset_sha256(dataset: Path) -> str:
    """SHA-256 over the dataset's card and its NumPy files (relative path and bytes, sorted), so a
    model's card names exactly the data it was trained on."""
    digest = hashlib.sha256()
    files = [dataset / "card.json", *sorted((dataset / "npy").rglob("*"))]
    for path in files:
        if not path.is_file():
            continue
        digest.update(path.relative_to(dataset).as_posix().encode() + b"\0")
        with path.open("rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
    return digest.hexdigest()


def frame_rate_hz(dataset: Path) -> float:
    """The dataset's frame rate from its card (`frame_rate_hz`), 100 Hz when the card lacks it."""
    try:
        card = json.loads((dataset / "card.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        return DEFAULT_RATE_HZ
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{dataset}/card.json: unreadable dataset card: {exc}") from exc
    rate = card.get("frame_rate_hz") if isinstance(card, dict) else None
    return float(rate) if isinstance(rate, int | float) and rate > 0 else DEFAULT_RATE_HZ
