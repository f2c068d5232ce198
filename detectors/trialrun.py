"""One trial as an evaluation sees it: its labelled samples, and a detector's outputs over it.

The samples are labelled by the labeller's own path (`labeller.index.label_loaded`, as the export
does), so the windows, labels and slip types are the dataset's. `offline_outputs` runs a detector
over a trial in sample order, one window ending at every sample, each call timed: what a live
runner does at the loop's pace, computed as fast as the detector allows. A real-pace replay
through the recorder's sync loop produces the same stream; the recorder is a layer this package
may not import, so the command line hands that replay in as an `OutputSource`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from detectors.base import Detector
from detectors.errors import EvaluationError
from detectors.metrics import OutputStream
from labeller.annotate import DIRECTION_KINDS, TrialConditions
from labeller.config import ExportConfig
from labeller.errors import LabellerError
from labeller.frames import vector_columns
from labeller.index import label_loaded
from labeller.sources import load_trial, sha256_file

log = logging.getLogger(__name__)

#: Produces a detector's output stream over one trial file (offline, or a replay at some pace).
OutputSource = Callable[[Path, "TrialSamples", Detector], OutputStream]


@dataclass(frozen=True)
class TrialSamples:
    """A trial's per-sample arrays after labelling (unlabelled samples: labelled False)."""

    path: Path
    conditions: TrialConditions
    stamp_ns: npt.NDArray[np.int64]
    counts: npt.NDArray[np.float32]  # (N, 6) pressure_zeroed_counts, the export's input
    labelled: npt.NDArray[np.bool_]
    slip: npt.NDArray[np.bool_]  # False where not labelled
    slip_type: npt.NDArray[np.int8]  # index into labeller.label.SLIP_TYPES; 0 where not labelled
    direction_kind: npt.NDArray[np.int8]  # index into labeller.annotate.DIRECTION_KINDS
    window_ends: npt.NDArray[np.int64]  # rows where a valid window of the export ends


def load_samples(path: Path, config: ExportConfig) -> TrialSamples:
    """Label one trial file as the export does with `config`."""
    try:
        labelled = label_loaded(load_trial(path, skip_damaged=True), config)
    except LabellerError as exc:
        raise EvaluationError(f"{path}: {exc}") from exc
    frame = labelled.frame
    ok = frame.get_column("labelled").to_numpy().astype(np.bool_)
    kinds = frame.get_column("direction_kind").to_physical().fill_null(0).to_numpy()
    return TrialSamples(
        path=path,
        conditions=labelled.conditions,
        stamp_ns=frame.get_column("stamp_ns").to_numpy().astype(np.int64),
        counts=frame.select(vector_columns("pressure_zeroed_counts")).to_numpy().astype(np.float32),
        labelled=ok,
        slip=frame.get_column("slip").fill_null(False).to_numpy().astype(np.bool_) & ok,
        slip_type=frame.get_column("slip_type").to_physical().fill_null(0).to_numpy().astype(np.int8),
        direction_kind=np.asarray(kinds, dtype=np.int8),
        window_ends=labelled.window_ends,
    )


def direction_names(kinds: npt.NDArray[np.int8]) -> list[str]:
    """Direction kind names of codes."""
    return [DIRECTION_KINDS[int(k)] for k in kinds]


def offline_outputs(path: Path, samples: TrialSamples, detector: Detector) -> OutputStream:
    """The detector over every window of the trial ending at a sample, in order, one call each.

    A window is the `window` samples up to and including its last; windows holding a non-finite
    count (an invalid sample) get no output, as the export never makes such a window. Each output
    is stamped with its last sample and the measured time of its call (batch of one, as live).
    """
    width = detector.input.window
    counts = samples.counts
    n = counts.shape[0]
    if n < width:
        return OutputStream.of(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.int64))
    bad = ~np.isfinite(counts).all(axis=1)
    run = np.concatenate([[0], np.cumsum(bad)])
    ends = np.arange(width - 1, n)
    ends = ends[(run[ends + 1] - run[ends + 1 - width]) == 0]
    probability = np.empty(ends.shape[0], dtype=np.float32)
    inference = np.empty(ends.shape[0], dtype=np.int64)
    for k, end in enumerate(ends.tolist()):
        window = counts[end - width + 1 : end + 1][None]
        started = time.perf_counter_ns()
        probability[k] = detector.predict(window)[0]
        inference[k] = time.perf_counter_ns() - started
    log.debug("%s: %d outputs offline", path.name, ends.shape[0])
    return OutputStream.of(samples.stamp_ns[ends], probability, inference)


def find_by_sha(root: Path, wanted: Mapping[str, str]) -> dict[str, Path]:
    """The files under `root` whose sha256 is a key of `wanted` (sha -> file name).

    Files named as the card names them are hashed first, so a folder of the source trials is found
    without hashing every other file in it.
    """
    if not root.is_dir():
        raise EvaluationError(f"--trials {root}: not a directory")
    found: dict[str, Path] = {}
    names = set(wanted.values())
    candidates = sorted(root.rglob("*.mcap"))
    ordered: Iterable[Path] = [p for p in candidates if p.name in names] + [
        p for p in candidates if p.name not in names
    ]
    for path in ordered:
        if len(found) == len(wanted):
            break
        digest = sha256_file(path)
        if digest in wanted and digest not in found:
            found[digest] = path
    return found
