"""Reading a dataset's windows for training: the one place detectors open an export.

Until the labeller's window view (`labeller.windowview.open_split`) lands, `open_split` here
memory-maps the materialised arrays of the NumPy export (`npy/<split>/pressure_counts.npy`,
`labels.npy`; labeller/export_npy.py), so swapping it for the window view is one edit. Nothing is
read into memory until a caller asks for a batch of windows.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from detectors.base import N_CHANNELS
from detectors.errors import DatasetError

F32 = npt.NDArray[np.float32]
DEFAULT_RATE_HZ = 100.0


@dataclass(frozen=True)
class SplitWindows:
    """The windows and labels of one split (memory-mapped; `windows` copies a batch out)."""

    dataset: Path
    split: str
    counts: np.ndarray  # (N, W, 6) float32, memory-mapped
    labels: npt.NDArray[np.int8]  # (N,)

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @property
    def window(self) -> int:
        return int(self.counts.shape[1])

    def windows(self, index: slice | npt.NDArray[np.intp]) -> F32:
        """A batch (B, W, 6) float32 in memory (sorted indices read the file in order)."""
        return np.ascontiguousarray(self.counts[index], dtype=np.float32)


@dataclass(frozen=True)
class TrainingData:
    """What training reads: the dataset's train and val splits and its frame rate."""

    dataset: Path
    train: SplitWindows
    val: SplitWindows
    rate_hz: float


def open_split(dataset: Path, split: str) -> SplitWindows:
    """The windows of `split` ("train", "val" or "test") of the export in `dataset`."""
    folder = dataset / "npy" / split
    if not dataset.is_dir():
        raise DatasetError(f"{dataset}: no such dataset directory")
    counts_path, labels_path = folder / "pressure_counts.npy", folder / "labels.npy"
    if not counts_path.is_file() or not labels_path.is_file():
        raise DatasetError(
            f"{dataset}: no {split} split of NumPy windows ({folder}/pressure_counts.npy and labels.npy); "
            "export it with `slipkit export --format npy`"
        )
    try:
        counts = np.load(counts_path, mmap_mode="r")
        labels = np.load(labels_path, mmap_mode="r")
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{folder}: cannot read the split's arrays: {exc}") from exc
    if counts.ndim != 3 or counts.shape[2] != N_CHANNELS or labels.shape != counts.shape[:1]:
        raise DatasetError(
            f"{folder}: windows {counts.shape} and labels {labels.shape} do not match "
            f"(expected (N, W, {N_CHANNELS}) and (N,))"
        )
    return SplitWindows(dataset=dataset, split=split, counts=counts, labels=np.asarray(labels, np.int8))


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
