"""Finding trial files and loading the frames the labeller needs (the only I/O on trials).

Unfinished (`.mcap.partial`), unreadable, incomplete or metadata-less trials raise
UnusableTrialError with a reason a user can act on; the exporter lists them and skips them. A
trial the operator marked bad (its `review` record) is refused with MarkedBadError when asked.
Directories are searched recursively, except the folders a campaign sets interrupted or refused
trials aside in (`aborted/`, `rejected/`): those are read only when asked, or named directly.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from labeller.errors import MarkedBadError, UnusableTrialError
from schemas.errors import MetadataError, TrialError
from schemas.metadata import Calibration, ContactInfo, Review, RigInfo, TrialInfo
from schemas.remote import RemoteConfig, RemoteFile, fetch, is_url, list_trials, local_path
from schemas.topics import MANEUVER_STATE, SYNC_SAMPLE
from schemas.trial import PARTIAL_SUFFIX, TrialReader

log = logging.getLogger(__name__)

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
    damage: tuple[str, ...] = ()  # damaged chunks left out (with skip_damaged), one line each
    contact: ContactInfo | None = None  # how its contact is decided (None: a trial without the record)
    tare_noise_counts: float | None = None  # the unit's mean Padc noise at its tare (None: unknown)
    review: Review | None = None  # the operator's verdict (None: never marked)


def is_trial_name(path: Path) -> bool:
    """Whether a file name looks like a (finished or partial) trial."""
    return path.name.endswith(TRIAL_SUFFIX) or path.name.endswith(TRIAL_SUFFIX + PARTIAL_SUFFIX)


@dataclass(frozen=True)
class Found:
    """The trial files of some inputs, and those left out because they sit in a set-aside folder."""

    paths: list[Path]  # local files; a trial named by URL is its cached local copy (schemas.remote)
    set_aside: list[Path | str]  # a remote one by its URL


@dataclass(frozen=True)
class Listing:
    """The trial files of some inputs before anything is read: local paths and remote objects."""

    local: list[Path]
    remote: list[RemoteFile]
    set_aside: list[Path | str]


def _set_aside(path: Path, root: Path) -> bool:
    # Only folders below the directory given count: naming OUT/aborted itself reads it.
    return any(part in SET_ASIDE_DIRS for part in path.relative_to(root).parts[:-1])


def _order(path: Path) -> tuple[str, str]:
    return str(path.resolve()), str(path)


def list_trials_in(
    inputs: Iterable[Path | str], *, include_set_aside: bool = False, remote: RemoteConfig | None = None
) -> Listing:
    """The trial files named by `inputs` (see `find_trials`), remote ones listed, not downloaded."""
    found: set[Path] = set()
    aside: set[Path] = set()
    remote_found: dict[str, RemoteFile] = {}
    remote_aside: list[str] = []
    for item in inputs:
        if is_url(item):
            kept, left = list_trials(str(item), () if include_set_aside else SET_ASIDE_DIRS, remote)
            remote_found.update((f.url, f) for f in kept)
            remote_aside += [f.url for f in left]
            continue
        entry = local_path(str(item))
        if entry.is_dir():
            for p in entry.rglob("*"):
                if not (p.is_file() and is_trial_name(p)):
                    continue
                (aside if not include_set_aside and _set_aside(p, entry) else found).add(p)
        else:
            found.add(entry)
    return Listing(
        sorted(found, key=_order),
        [remote_found[url] for url in sorted(remote_found)],
        [*sorted(aside - found, key=_order), *sorted(set(remote_aside) - remote_found.keys())],
    )


def find_trials(
    inputs: Iterable[Path | str], *, include_set_aside: bool = False, remote: RemoteConfig | None = None
) -> Found:
    """Trial files named directly or found under directories (recursively), sorted, unique.

    Files under an `aborted/` or `rejected/` folder of a directory given are left out (listed in
    `set_aside`) unless `include_set_aside`; a file named directly is always kept. Paths that do
    not exist are kept, so loading reports them like any other unusable trial. A URL (s3://…)
    names a remote file or folder the same way; its trials are downloaded into the local cache
    and read there (RemoteError when the store cannot be read).
    """
    listing = list_trials_in(inputs, include_set_aside=include_set_aside, remote=remote)
    return Found(listing.local + [fetch(f, remote) for f in listing.remote], listing.set_aside)


def discover(inputs: Iterable[Path | str], *, include_set_aside: bool = False) -> list[Path]:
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


def _check_calibration(reader: TrialReader) -> Calibration | None:
    # only its tare noise is used (the contact noise level): an invalid record is worth a
    # warning, not the trial
    try:
        return reader.record(Calibration)
    except MetadataError as exc:
        log.warning("%s: ignoring its invalid calibration metadata: %s", reader.path.name, exc)
        return None


def load_trial(path: Path, *, skip_damaged: bool = False, refuse_bad: bool = False) -> LoadedTrial:
    """Metadata, /sync/sample and (if recorded) /maneuver/state of a finished trial.

    A chunk failing its CRC makes the trial unusable, or with `skip_damaged` its messages are
    left out and `damage` says so. With `refuse_bad`, a trial marked bad raises MarkedBadError
    before its streams are read.
    """
    if path.name.endswith(PARTIAL_SUFFIX):
        raise UnusableTrialError(
            f"{path.name} is an unfinished recording; run `slipkit recover` on it first."
        )
    try:
        with TrialReader(path, skip_damaged=skip_damaged) as reader:
            if not reader.finished or reader.torn_tail:
                raise UnusableTrialError(
                    f"{path.name} is incomplete (no index or a damaged tail); "
                    f"run `slipkit recover` on it first."
                )
            trial, rig, contact, review = reader.trial, reader.rig, reader.contact, reader.review
            if refuse_bad and review is not None and review.bad:
                raise marked_bad(path, review)
            calibration = _check_calibration(reader)
            if rig is None:
                raise UnusableTrialError(
                    f"{path.name} has no 'rig' metadata, so its sensor frame and rate are unknown."
                )
            if SYNC_SAMPLE not in reader.channels:
                raise UnusableTrialError(f"{path.name} has no {SYNC_SAMPLE} stream to label.")
            samples = reader.frame(SYNC_SAMPLE)
            maneuver = reader.frame(MANEUVER_STATE) if MANEUVER_STATE in reader.channels else None
            damaged = reader.damaged_chunks() if skip_damaged else []
            origin = int(samples.get_column("log_time_ns").to_numpy().min()) if samples.height else 0
            damage = tuple(d.describe(origin) for d in damaged)
    except UnusableTrialError:
        raise
    except (TrialError, OSError) as exc:
        raise UnusableTrialError(f"{path.name} cannot be read: {_reason(exc, path)}") from exc
    if samples.height == 0:
        raise UnusableTrialError(f"{path.name} has no {SYNC_SAMPLE} messages to label.")
    return LoadedTrial(
        path=path,
        trial=trial,
        rig=rig,
        samples=samples,
        maneuver=maneuver,
        damage=damage,
        contact=contact,
        tare_noise_counts=unit_tare_noise(calibration, rig.unit),
        review=review,
    )


def marked_bad(path: Path, review: Review) -> MarkedBadError:
    """The error naming a trial marked bad, and why."""
    why = f": {review.note}" if review.note else ""
    return MarkedBadError(f"{path.name} is marked bad{why}", note=review.note)


def unit_tare_noise(calibration: Calibration | None, unit: int) -> float | None:
    """The mean tare noise (Padc rms) of the unit's barometers, when the record has it."""
    if calibration is None:
        return None
    noise = [b.zero_noise_counts for b in calibration.barometers if b.row == unit]
    known = [n for n in noise if n is not None]
    return sum(known) / len(known) if known else None
