"""Finding trial files and loading the frames the labeller needs (the only I/O on trials).

Unfinished (`.mcap.partial`), unreadable, incomplete or metadata-less trials raise
UnusableTrialError with a reason a user can act on; the exporter lists them and skips them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from labeller.errors import UnusableTrialError
from schemas.errors import TrialError
from schemas.metadata import RigInfo, TrialInfo
from schemas.topics import MANEUVER_STATE, SYNC_SAMPLE
from schemas.trial import PARTIAL_SUFFIX, TrialReader

TRIAL_SUFFIX = ".mcap"
_HASH_BLOCK = 1 << 20


@dataclass(frozen=True)
class LoadedTrial:
    """A trial's metadata and the frames the labeller uses."""

    path: Path
    trial: TrialInfo
    rig: RigInfo
    samples: pl.DataFrame
    maneuver: pl.DataFrame | None


def is_trial_name(path: Path) -> bool:
    """Whether a file name looks like a (finished or partial) trial."""
    return path.name.endswith(TRIAL_SUFFIX) or path.name.endswith(TRIAL_SUFFIX + PARTIAL_SUFFIX)


def discover(inputs: Iterable[Path]) -> list[Path]:
    """Trial files named directly or found under directories (recursively), sorted, unique.

    Paths that do not exist are kept, so loading reports them like any other unusable trial.
    """
    found: set[Path] = set()
    for entry in inputs:
        if entry.is_dir():
            found.update(p for p in entry.rglob("*") if p.is_file() and is_trial_name(p))
        else:
            found.add(entry)
    return sorted(found, key=lambda p: (str(p.resolve()), str(p)))


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's content."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while block := f.read(_HASH_BLOCK):
            digest.update(block)
    return digest.hexdigest()


def _reason(exc: BaseException, path: Path) -> str:
    # Reader messages start with the full path; the card names files only (reproducible bytes).
    text = str(exc).replace(str(path), path.name)
    return text.removeprefix(f"{path.name}: ")


def load_trial(path: Path) -> LoadedTrial:
    """Metadata, /sync/sample and (if recorded) /maneuver/state of a finished trial."""
    if path.name.endswith(PARTIAL_SUFFIX):
        raise UnusableTrialError(
            f"{path.name} is an unfinished recording; run `slipkit recover` on it first."
        )
    try:
        with TrialReader(path) as reader:
            if not reader.finished or reader.torn_tail:
                raise UnusableTrialError(
                    f"{path.name} is incomplete (no index or a damaged tail); "
                    f"run `slipkit recover` on it first."
                )
            trial, rig = reader.trial, reader.rig
            if rig is None:
                raise UnusableTrialError(
                    f"{path.name} has no 'rig' metadata, so its sensor frame and rate are unknown."
                )
            if SYNC_SAMPLE not in reader.channels:
                raise UnusableTrialError(f"{path.name} has no {SYNC_SAMPLE} stream to label.")
            samples = reader.frame(SYNC_SAMPLE)
            maneuver = reader.frame(MANEUVER_STATE) if MANEUVER_STATE in reader.channels else None
    except UnusableTrialError:
        raise
    except (TrialError, OSError) as exc:
        raise UnusableTrialError(f"{path.name} cannot be read: {_reason(exc, path)}") from exc
    if samples.height == 0:
        raise UnusableTrialError(f"{path.name} has no {SYNC_SAMPLE} messages to label.")
    return LoadedTrial(path=path, trial=trial, rig=rig, samples=samples, maneuver=maneuver)
