"""Pass one of the export: each trial labelled, windowed and staged; only its counts are kept.

Trials are indexed `ExportConfig.threads` at a time (polars, numpy and zstd release the GIL), in
input order, so at most that many trials are in memory at once.
"""

from __future__ import annotations

import contextlib
import logging
from collections import deque
from collections.abc import Sequence
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from labeller import export_parquet
from labeller.annotate import TrialConditions
from labeller.config import ExportConfig
from labeller.contact import ContactCheck
from labeller.errors import FrameError, MarkedBadError, UnusableTrialError
from labeller.label import STATUSES
from labeller.samples import LabelledTrial, label_loaded_trial
from labeller.sources import LoadedTrial, load_trial, sha256_file
from schemas.remote import RemoteFile, cached

log = logging.getLogger(__name__)


class ProgressHook(Protocol):
    """Receives progress: a phase with its number of trials, then one call per trial."""

    def start(self, phase: str, total: int) -> None: ...

    def advance(self, item: str) -> None: ...


@dataclass
class TrialIndex:
    """Pass-one result of one trial: its facts and window counts, a few hundred bytes.

    Nothing per window is kept, so memory does not grow with the data: pass two finds the windows
    again in the staged samples and picks `kept` of them per class.
    """

    file: str
    sha256: str
    trial_id: str
    conditions: TrialConditions
    samples: int
    labelled: int
    slip_samples: int
    windows: tuple[int, int]  # valid windows: (no slip, slip)
    staged: Path
    frame_rate_hz: float = 0.0  # of the source samples (before any resampling)
    invalid: dict[str, int] = field(default_factory=dict)  # invalid samples per field and "total"
    statuses: dict[str, int] = field(default_factory=dict)  # samples per label status
    longest_segment: int = 0  # rows in the longest stretch without a gap or invalid sample
    split: str = ""
    kept: tuple[int, int] = (0, 0)  # windows selected by the balancing: (no slip, slip)
    damage: tuple[str, ...] = ()  # damaged chunks whose messages were left out
    contact: ContactCheck = field(default_factory=lambda: ContactCheck(rule="unrecorded"))


@dataclass(frozen=True)
class Indexed:
    """Pass one's result: the usable trials (sorted by trial id), the unusable ones as (file,
    reason), and those marked bad as (file, note), left out (ExportConfig.include_bad)."""

    indexed: list[TrialIndex]
    skipped: list[tuple[str, str]]
    bad: list[tuple[str, str]]


def label_loaded(loaded: LoadedTrial, config: ExportConfig) -> LabelledTrial:
    """Label and window a loaded trial as the export does with `config`."""
    try:
        return label_loaded_trial(
            loaded, label=config.label, window=config.window, resample_hz=config.resample_hz
        )
    except FrameError as exc:
        raise UnusableTrialError(f"{loaded.path.name}: {exc}") from exc


def index_trial(source: Path | RemoteFile, staged: Path, config: ExportConfig) -> TrialIndex:
    """Load, label and window one trial (a remote one downloaded first); write its samples table
    to `staged`."""
    if isinstance(source, RemoteFile):
        with cached(source) as copy:  # held while read; the cache may evict it afterwards
            return _index_local(copy, staged, config)
    return _index_local(source, staged, config)


def _index_local(path: Path, staged: Path, config: ExportConfig) -> TrialIndex:
    loaded = load_trial(path, skip_damaged=True, refuse_bad=not config.include_bad)
    labelled = label_loaded(loaded, config)
    export_parquet.write_table(labelled.frame, staged)
    frame = labelled.frame
    slip = int(labelled.window_labels.sum())
    codes = frame.get_column("status").to_physical().to_numpy()
    statuses = np.bincount(codes, minlength=len(STATUSES))
    return TrialIndex(
        file=path.name,
        sha256=sha256_file(path),
        trial_id=loaded.trial.trial_id,
        conditions=labelled.conditions,
        samples=frame.height,
        labelled=int(frame.get_column("labelled").sum()),
        slip_samples=int(frame.get_column("slip").sum()),
        windows=(len(labelled.window_ends) - slip, slip),
        staged=staged,
        frame_rate_hz=labelled.frame_rate_hz,
        invalid=labelled.invalid,
        statuses={s: int(n) for s, n in zip(STATUSES, statuses.tolist(), strict=True)},
        longest_segment=labelled.longest_segment,
        damage=loaded.damage,
        contact=labelled.contact,
    )


def index_or_reason(
    source: Path | RemoteFile, staged: Path, config: ExportConfig
) -> TrialIndex | UnusableTrialError:
    """`index_trial`, an unusable trial returned rather than raised: an expected outcome, which a
    cluster's worker would otherwise log as a failed task."""
    try:
        return index_trial(source, staged, config)
    except UnusableTrialError as exc:
        return exc


def _name(source: Path | RemoteFile) -> str:
    return source.name if isinstance(source, Path) else source.url.rstrip("/").rsplit("/", 1)[-1]


def index_trials(
    paths: Sequence[Path | RemoteFile],
    staging: Path,
    config: ExportConfig,
    progress: ProgressHook | None,
    executor: Executor | None = None,
) -> Indexed:
    """Index every trial (sorted by trial id); unusable ones are returned as (file, reason).

    `executor` (labeller.cluster) runs the trials elsewhere, all submitted at once; by default
    `config.threads` run here at a time.
    """
    indexed: list[TrialIndex] = []
    skipped: list[tuple[str, str]] = []
    bad: list[tuple[str, str]] = []
    seen: dict[str, str] = {}
    if progress:
        progress.start("labelling", len(paths))
    todo = iter(enumerate(paths))
    pending: deque[tuple[str, Future[TrialIndex | UnusableTrialError]]] = deque()
    in_flight = config.threads if executor is None else max(len(paths), 1)
    with contextlib.ExitStack() as stack:
        pool = executor or stack.enter_context(
            ThreadPoolExecutor(max_workers=config.threads, thread_name_prefix="label")
        )

        def submit_next() -> None:
            nxt = next(todo, None)
            if nxt is not None:
                k, path = nxt
                name = _name(path)
                pending.append(
                    (name, pool.submit(index_or_reason, path, staging / f"{k:06d}.parquet", config))
                )

        for _ in range(in_flight):
            submit_next()
        while pending:
            name, future = pending.popleft()
            submit_next()
            try:
                item = future.result()
                if isinstance(item, UnusableTrialError):
                    raise item
                if item.trial_id in seen:
                    item.staged.unlink()
                    raise UnusableTrialError(
                        f"{name} has trial id {item.trial_id!r}, already used by "
                        f"{seen[item.trial_id]}; trial ids must be unique in a dataset."
                    )
                seen[item.trial_id] = item.file
                indexed.append(item)
            except MarkedBadError as exc:  # the operator's choice, not a fault (strict mode allows it)
                log.info("leaving out %s: %s", name, exc)
                bad.append((name, exc.note))
            except UnusableTrialError as exc:
                log.info("skipping %s: %s", name, exc)
                skipped.append((name, str(exc)))
            if progress:
                progress.advance(name)
    return Indexed(sorted(indexed, key=lambda i: i.trial_id), skipped, bad)
