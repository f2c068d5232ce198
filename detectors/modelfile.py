"""The model file: one `.npz` of named arrays plus `meta`, a 0-d unicode array holding JSON.

`meta` = {"kind": "tcn" | "psd", "format": 1, "window": W, "channels": [0..5],
"normalisation": {...}, "card": {...}} (docs/detectors.md). Written to a temporary name and
renamed, so a crash never leaves half a model under the final name; read without pickles.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import numpy.typing as npt

from detectors.base import N_CHANNELS, DetectorIdentity, DetectorInput
from detectors.errors import ModelFileError

FORMAT = 1
META = "meta"
savez: Callable[..., None] = np.savez  # typed loosely: the array names are the keywords


@dataclass(frozen=True)
class ModelFile:
    """A model file's arrays and metadata, as read."""

    path: Path
    sha256: str
    meta: dict[str, Any]
    arrays: dict[str, npt.NDArray[Any]]

    @property
    def window(self) -> int:
        return int(self.meta["window"])

    @property
    def channels(self) -> tuple[int, ...]:
        return tuple(int(c) for c in self.meta["channels"])

    def array(self, name: str) -> npt.NDArray[Any]:
        """One array, or a ModelFileError naming it."""
        if name not in self.arrays:
            raise ModelFileError(f"{self.path}: the {self.meta['kind']} model has no array {name!r}")
        return self.arrays[name]


def save_model(
    path: Path,
    *,
    kind: str,
    window: int,
    channels: Sequence[int],
    arrays: Mapping[str, npt.ArrayLike],
    normalisation: Mapping[str, Any],
    card: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> str:
    """Write the model file atomically; returns its SHA-256. `extra`: further `meta` keys (the
    network's architecture)."""
    if META in arrays:
        raise ValueError(f"{META!r} is reserved for the model's metadata")
    meta = {
        "kind": kind,
        "format": FORMAT,
        "window": int(window),
        "channels": [int(c) for c in channels],
        "normalisation": dict(normalisation),
        "card": dict(card),
        **dict(extra or {}),
    }
    tmp = path.with_name(f".{path.name}.writing")
    try:
        with tmp.open("wb") as f:
            payload = {
                META: np.array(json.dumps(meta, sort_keys=True)),
                **{k: np.asarray(v) for k, v in arrays.items()},
            }
            savez(f, **payload)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ModelFileError(f"{path}: cannot write the model: {exc.strerror or exc}") from exc
    return _sha256(path)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def _read(path: Path) -> tuple[dict[str, Any], dict[str, npt.NDArray[Any]]]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except IsADirectoryError:
        raise ModelFileError(f"{path}: is a directory, not a model file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelFileError(f"{path}: not a readable model file (.npz): {exc}") from None
    if not isinstance(arrays, dict) or META not in arrays:
        raise ModelFileError(f"{path}: not a slipkit model file (no {META!r} entry)")
    raw = arrays.pop(META)
    try:
        meta = json.loads(str(raw[()]))
    except (ValueError, TypeError, IndexError) as exc:
        raise ModelFileError(f"{path}: the model's {META!r} entry is not JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{path}: the model's {META!r} entry is not a JSON object")
    return meta, arrays


def load_model(
    path: Path, kind: str, *, window: int | None = None, channels: Sequence[int] | None = None
) -> ModelFile:
    """Read a model file of `kind`, refusing another kind, format, window or channel set."""
    meta, arrays = _read(path)
    if meta.get("kind") != kind:
        raise ModelFileError(f"{path}: a {meta.get('kind')!r} model, not a {kind!r} one")
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{path}: model format {meta.get('format')!r}; this slipkit reads {FORMAT}")
    try:
        got_window = int(meta["window"])
        got_channels = [int(c) for c in meta["channels"]]
        meta["normalisation"] = dict(meta.get("normalisation", {}))
        meta["card"] = dict(meta.get("card", {}))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(
            f"{path}: the model's metadata lacks a valid window or channels ({exc})"
        ) from None
    if window is not None and got_window != window:
        raise ModelFileError(f"{path}: a model for windows of {got_window} samples, not {window}")
    if channels is not None and got_channels != list(channels):
        wanted = list(channels)
        raise ModelFileError(
            f"{path}: a model for {len(got_channels)} channels {got_channels}, not {len(wanted)} {wanted}"
        )
    return ModelFile(path=path, sha256=_sha256(path), meta=meta, arrays=arrays)


class FromModelFile:
    """What the shipped detectors share: made from their model file (`load`, refused for another
    kind, window or channels), they answer `input` and `identity` from it."""

    KIND: ClassVar[str]
    _input: DetectorInput
    _identity: DetectorIdentity

    def __init__(self, model: ModelFile) -> None:
        raise NotImplementedError

    @classmethod
    def load(cls, path: Path, *, window: int | None = None) -> Self:
        return cls(load_model(path, cls.KIND, window=window, channels=range(N_CHANNELS)))

    @property
    def input(self) -> DetectorInput:
        return self._input

    @property
    def identity(self) -> DetectorIdentity:
        return self._identity
