"""The dataset export: label every trial, split by trial, balance, write the formats, the card.

Two passes keep memory flat in the number of trials and hours: pass one labels and windows each
trial, stages its samples table on disk and keeps only per-trial counts; the split (by trial) and
the balancing (how many windows each trial keeps per class) work on those counts; pass two reads
back the staged columns one trial at a time, picks its windows and writes each format. The
dataset is built beside the output directory and renamed into place at the end, so a failed
export never leaves a half-written dataset.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labeller import export_parquet
from labeller.balance import allocate
from labeller.card import CardInputs, build_card, card_json, render_readme
from labeller.config import SPLITS, ExportConfig, Format
from labeller.errors import (
    DatasetExistsError,
    DatasetWriteError,
    InvalidSamplesError,
    LabelConfigError,
    LabellerError,
    UnusableTrialError,
)
from labeller.index import ProgressHook, TrialIndex, index_trials
from labeller.rates import check_rates
from labeller.sources import SET_ASIDE_DIRS, list_trials_in
from labeller.split import SplitItem, assign_splits
from labeller.validity import describe
from labeller.writers import DatasetWriters, file_notes, trial_entries
from schemas.remote import RemoteFile

log = logging.getLogger(__name__)

STAGING = ".staging"
_LISTED = 5  # trials named in an error about many


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote."""

    root: Path
    card: dict[str, Any]
    skipped: tuple[tuple[str, str], ...]
    seconds: dict[str, float]  # wall time per phase (not written into the dataset)
    set_aside: tuple[Path | str, ...] = ()  # trials left out: in aborted/ or rejected/ of an input directory
    marked_bad: tuple[tuple[str, str], ...] = ()  # trials left out as marked bad: (file, note)


def _check_output(output: Path) -> None:
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise DatasetExistsError(
            f"{output} already exists and is not an empty directory; choose a new dataset "
            "directory or remove the old one."
        )


def _listing(reasons: Sequence[str]) -> str:
    shown = "; ".join(reasons[:_LISTED])
    return shown + (f"; and {len(reasons) - _LISTED} more" if len(reasons) > _LISTED else "")


def _no_window_reason(item: TrialIndex) -> str:
    """Why no window fits in one trial, in the terms a user can act on."""
    name = f"trial {item.trial_id} ({item.file})"
    total = item.invalid.get("total", 0)
    if item.samples and total == item.samples:
        return f"all {item.samples} samples of {name} are invalid: {describe(item.invalid)}"
    if item.labelled == 0:
        why = ", ".join(f"{s.replace('_', ' ')} {n}" for s, n in item.statuses.items() if n and s != "ok")
        return f"none of the {item.samples} samples of {name} is labelled ({why})"
    invalid = f" ({total} samples are invalid: {describe(item.invalid)})" if total else ""
    return (
        f"the longest stretch of {name} without a gap or an invalid sample is "
        f"{item.longest_segment} samples{invalid}"
    )


def _check_indexed(
    indexed: list[TrialIndex],
    skipped: list[tuple[str, str]],
    damaged: list[tuple[str, str]],
    paths: Sequence[Path | RemoteFile],
    config: ExportConfig,
    *,
    bad: Sequence[tuple[str, str]] = (),
) -> None:
    """Refuse what pass one found unusable: skipped trials, damaged chunks or invalid samples in
    strict mode, nothing usable, mixed frame rates, no window anywhere."""
    if skipped and config.strict:
        listing = " ".join(reason for _, reason in skipped)
        raise UnusableTrialError(
            f"{len(skipped)} of {len(paths)} trials are unusable and strict mode is on: {listing}"
        )
    if damaged and config.strict:
        listing = "; ".join(f"{file}: {line}" for file, line in damaged)
        raise UnusableTrialError(f"{len(damaged)} chunk(s) fail their CRC and strict mode is on: {listing}")
    if not indexed:
        listing = " ".join(reason for _, reason in skipped)
        if bad:
            listing += f" {len(bad)} marked bad: {', '.join(f for f, _ in bad)} (--include-bad exports them)."
        raise UnusableTrialError(f"none of the {len(paths)} trials is usable: {listing.strip()}")
    if config.resample_hz is None:
        check_rates([(i.file, i.frame_rate_hz) for i in indexed], config.window.length)
    invalid = [i for i in indexed if i.invalid.get("total", 0)]
    if invalid and config.strict:
        reasons = [
            f"{i.file}: {i.invalid['total']} of {i.samples} samples, {describe(i.invalid)}" for i in invalid
        ]
        raise InvalidSamplesError(
            f"{len(invalid)} of {len(indexed)} trials have invalid samples and strict mode is on: "
            f"{_listing(reasons)}"
        )
    if not any(sum(i.windows) for i in indexed):
        length = config.window.length
        reasons = [_no_window_reason(i) for i in indexed]
        longest = (
            max(i.longest_segment for i in indexed if i.labelled) if any(i.labelled for i in indexed) else 0
        )
        hint = f"; choose a --window of at most {longest} samples" if 0 < longest < length else ""
        raise LabelConfigError(
            f"no valid window of {length} samples fits in any of the {len(indexed)} trials: "
            f"{_listing(reasons)}{hint}."
        )


def _assign(indexed: list[TrialIndex], config: ExportConfig) -> None:
    held = [
        all(i.conditions.matches(h) for h in config.holdout) if config.holdout else False for i in indexed
    ]
    if config.holdout and not any(held):
        wanted = " ".join(h.to_text() for h in config.holdout)
        raise LabelConfigError(f"the holdout {wanted} matches none of the {len(indexed)} trials.")
    if config.holdout and all(held):
        raise LabelConfigError("the holdout matches every trial, leaving nothing to train on.")
    items = [
        SplitItem(trial_id=i.trial_id, group=i.conditions.group, weight=sum(i.windows), held_out=h)
        for i, h in zip(indexed, held, strict=True)
    ]
    assignment = assign_splits(items, config.split, config.seed)
    for item in indexed:
        item.split = assignment[item.trial_id]


def _balance(indexed: list[TrialIndex], config: ExportConfig) -> None:
    groups = {name: k for k, name in enumerate(sorted({i.conditions.group for i in indexed}))}
    for s, split in enumerate(SPLITS):
        members = [i for i in indexed if i.split == split]
        if not members:
            continue
        counts = np.array([i.windows for i in members], dtype=np.int64)
        group = np.array([groups[i.conditions.group] for i in members])
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, 1 + s]))
        kept = allocate(counts, group, config.balance, rng)
        for item, row in zip(members, kept, strict=True):
            item.kept = (int(row[0]), int(row[1]))


def _pass_two(
    indexed: list[TrialIndex], build: Path, config: ExportConfig, progress: ProgressHook | None
) -> DatasetWriters:
    writers = DatasetWriters(build, indexed, config)
    if progress:
        progress.start("writing", len(indexed))
    try:
        for k, item in enumerate(indexed):
            writers.add(k, item)
            if Format.PARQUET in writers.formats:
                target = export_parquet.samples_path(build, item.split, item.trial_id)
                target.parent.mkdir(parents=True, exist_ok=True)
                item.staged.rename(target)
            else:
                item.staged.unlink()
            if progress:
                progress.advance(item.trial_id)
    except BaseException:
        writers.abort()
        raise
    writers.finish(indexed)
    return writers


def export_dataset(
    inputs: Sequence[Path | str],
    output: Path,
    config: ExportConfig | None = None,
    progress: ProgressHook | None = None,
    executor: Executor | None = None,
) -> ExportResult:
    """Export the trials found in `inputs` (files or directories) as a dataset in `output`.

    `executor` runs the per-trial pass elsewhere (labeller.cluster); the output does not change.
    """
    config = config or ExportConfig()
    # Remote trials are downloaded by their own task (in parallel, and on the workers of a cluster)
    found = list_trials_in(inputs, include_set_aside=config.include_aborted)
    paths: list[Path | RemoteFile] = [*found.local, *found.remote]
    if not paths:
        aside = (
            f" ({len(found.set_aside)} set aside in {' or '.join(f'{d}/' for d in SET_ASIDE_DIRS)}; "
            "name that folder or pass --include-aborted to export them)"
            if found.set_aside
            else ""
        )
        raise LabellerError(
            f"no trial files (*.mcap) found in {', '.join(str(p) for p in inputs) or 'no input'}{aside}."
        )
    if found.set_aside:
        log.info("left out %d trials set aside in %s", len(found.set_aside), "/".join(SET_ASIDE_DIRS))
    _check_output(output)
    build = output.parent / f".{output.name}.exporting"
    try:
        if build.exists():
            shutil.rmtree(build)  # left by an export that was killed
        build.mkdir(parents=True)
    except OSError as exc:
        raise DatasetWriteError(f"{output}: cannot create the dataset: {exc.strerror or exc}") from exc
    try:
        started = time.perf_counter()
        found_trials = index_trials(paths, build / STAGING, config, progress, executor)
        indexed, skipped, bad = found_trials.indexed, found_trials.skipped, found_trials.bad
        seconds = {"label": time.perf_counter() - started}
        damaged = [(i.file, line) for i in indexed for line in i.damage]
        if bad:
            log.info("left out %d trials marked bad: %s", len(bad), ", ".join(f for f, _ in bad))
        _check_indexed(indexed, skipped, damaged, paths, config, bad=bad)
        _assign(indexed, config)
        _balance(indexed, config)
        started = time.perf_counter()
        writers = _pass_two(indexed, build, config, progress)
        card = build_card(
            CardInputs(
                config=config,
                trials=trial_entries(indexed),
                skipped=skipped,
                damaged=damaged,
                table=writers.table,
                files=file_notes(config),
                mat_dropped=writers.mat_dropped,
                marked_bad=bad,
            )
        )
        (build / "card.json").write_text(card_json(card), encoding="utf-8")
        (build / "README.md").write_text(render_readme(card), encoding="utf-8")
        shutil.rmtree(build / STAGING, ignore_errors=True)
        if output.exists():
            output.rmdir()
        build.rename(output)
        seconds["write"] = time.perf_counter() - started
        log.info("exported %d trials in %.2f s + %.2f s", len(indexed), seconds["label"], seconds["write"])
    except OSError as exc:
        shutil.rmtree(build, ignore_errors=True)
        if isinstance(exc, LabellerError):
            raise
        raise DatasetWriteError(f"{output}: cannot write the dataset: {exc.strerror or exc}") from exc
    except BaseException:
        shutil.rmtree(build, ignore_errors=True)
        raise
    return ExportResult(
        root=output,
        card=card,
        skipped=tuple(skipped),
        seconds=seconds,
        set_aside=tuple(found.set_aside),
        marked_bad=tuple(bad),
    )
