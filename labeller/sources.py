"""Finding trial files and loading the frames the labeller needs (the only I/O on trials).

Unfinished (`.mcap.partial`), unreadable, incomplete or metadata-less trials raise
UnusableTrialError with a reason a user can act on; the exporter lists them and skips them.
Directories are searched recursively, except the folders a campaign sets interrupted or refused
trials aside in (`aborted/`, `rejected/`): those are read only when asked, or named directly.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from labeller.errors import UnusableTrialError
from labeller.records import record_problem
from schemas.errors import TrialError
from schemas.metadata import RigInfo, TrialInfo
from schemas.topics import MANEUVER_STATE, SYNC_SAMPLE
from schemas.trial import PARTIAL_SUFFIX, TrialReader

TRIAL_SUFFIX = ".mcap"
#: Folders of a campaign's output that hold trials not meant for a dataset: `slipkit run` moves
#: interrupted trials to aborted/ (maneuvers.campaign.ABORTED_DIR) and refused ones to rejected/.
SET_ASIDE_DIRS = ("aborted", "rejected")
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


@dataclass(frozen=True)
class Found:
    """The trial files of some inputs, and those left out because they sit in a set-aside folder."""

    paths: list[Path]
    set_aside: list[Path]


def _set_aside(path: Path, root: Path) -> bool:
    # Only folders below the directory given count: naming OUT/aborted itself reads it.
    return any(part in SET_ASIDE_DIRS for part in path.relative_to(root).parts[:-1])


def _order(path: Path) -> tuple[str, str]:
    return str(path.resolve()), str(path)


def find_trials(inputs: Iterable[Path], *, include_set_aside: bool = False) -> Found:
    """Trial files named directly or found under directories (recursively), sorted, unique.

    Files under an `aborted/` or `rejected/` folder of a directory given are left out (listed in
    `set_aside`) unless `include_set_aside`; a file named directly is always kept. Paths that do
    not exist are kept, so loading reports them like any other unusable trial.
    """
    found: set[Path] = set()
    aside: set[Path] = set()
    for entry in inputs:
        if entry.is_dir():
            for p in entry.rglob("*"):
                if not (p.is_file() and is_trial_name(p)):
                    continue
                (aside if not include_set_aside and _set_aside(p, entry) else found).add(p)
        else:
            found.add(entry)
    return Found(sorted(found, key=_order), sorted(aside - found, key=_order))


def discover(inputs: Iterable[Path], *, include_set_aside: bool = False) -> list[Path]:
    """The trial files of `inputs` (see `find_trials`)."""
    return find_trials(inputs, include_set_aside=include_set_aside).paths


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
    for record in (trial, rig):
        if (problem := record_problem(record)) is not None:
            raise UnusableTrialError(f"{path.name} has malformed metadata: {problem}")
    if samples.height == 0:
        raise UnusableTrialError(f"{path.name} has no {SYNC_SAMPLE} messages to label.")
    return LoadedTrial(path=path, trial=trial, rig=rig, samples=samples, maneuver=maneuver)
