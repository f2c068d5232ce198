"""Measure a detector the way the thesis did: Tables 5.1-5.3, inference time, a trace to plot.

`evaluate_dataset` scores the test split of an exported dataset (its windows read through
`labeller.windowview`) and measures detection latency on the split's source trials, found by
their sha256 under a folder. `evaluate_trials` does the same on trial files: every valid window
of them (no balancing), latency on the same trials. The rules are in `detectors.metrics`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from detectors.base import N_CHANNELS, Detector, DetectorIdentity
from detectors.errors import EvaluationError, ModelFileError
from detectors.metrics import (
    CONSECUTIVE,
    THRESHOLD,
    ConditionScores,
    Detection,
    LatencyRow,
    OutputStream,
    Scores,
    detect,
    latency_table,
    per_condition,
    predicted,
    scores,
    transitions,
)
from detectors.trialrun import OutputSource, TrialSamples, find_by_sha, load_samples, offline_outputs
from labeller.annotate import DIRECTION_KINDS, direction_class, direction_kind_codes
from labeller.config import ExportConfig, LabelConfig, WindowConfig
from labeller.errors import LabellerError
from labeller.index import ProgressHook
from labeller.label import SLIP_TYPES
from labeller.sources import sha256_file
from labeller.windows import gather
from labeller.windowview import WindowView, open_split

log = logging.getLogger(__name__)

F32 = npt.NDArray[np.float32]
RULES = {
    "window": f"a window is predicted slip when the detector's probability is >= {THRESHOLD}",
    "weighted": "weighted figures average both classes' precision, recall and F1 by their support "
    "(scikit-learn's average='weighted'; a zero denominator counts as 0)",
    "registered": f"a slip is registered after {CONSECUTIVE} consecutive outputs >= {THRESHOLD} "
    "(one output per sample, the window ending at it)",
    "latency": "time from a labelled static->slip transition (its first slip sample) until the first "
    "registered output at or after it became available (output stamp + inference time); none before "
    "the slip ends is a miss, counted apart",
    "conditions": "a slip window is in the cell of its own slip type and direction (primary/oblique "
    "from its velocity) and its trial's speed and curvature; static windows are the negatives of every "
    "cell of their trial's speed and curvature",
}


@dataclass(frozen=True, kw_only=True)
class EvaluationConfig:
    """How an evaluation measures."""

    batch: int = 256  # windows per predict call when scoring, and for the amortised timing
    timed_windows: int = 200  # batch-1 calls timed for the per-window inference time
    seed: int = 0  # which windows are timed


@dataclass(frozen=True)
class InferenceTiming:
    """Per-window inference time: batch-1 calls, and amortised over one batch."""

    p50_ms: float
    p99_ms: float
    batch_ms_per_window: float
    batch: int
    calls: int

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready."""
        return {
            "p50_ms": self.p50_ms,
            "p99_ms": self.p99_ms,
            "batch_ms_per_window": self.batch_ms_per_window,
            "batch": self.batch,
            "calls": self.calls,
        }


@dataclass(frozen=True)
class Trace:
    """One trial's true labels and the detector's outputs over it (Figure 5.1)."""

    trial_id: str
    stamp_ns: npt.NDArray[np.int64]  # per sample
    label: npt.NDArray[np.float64]  # 1 slip, 0 static, nan unlabelled
    outputs: OutputStream
    transitions: int


@dataclass(frozen=True)
class Latency:
    """Table 5.3 and how it was measured ("" rows and a reason when it was not)."""

    rows: list[LatencyRow]
    overall: LatencyRow | None
    method: str
    trials: int
    skipped: str = ""  # why latency was not measured


@dataclass(frozen=True)
class Evaluation:
    """Everything a report shows."""

    identity: DetectorIdentity
    source: dict[str, Any]  # what was evaluated: kind, path, dataset sha256 or trial sha256s
    scores: Scores
    conditions: list[ConditionScores]
    inference: InferenceTiming
    latency: Latency
    trace: Trace | None
    rules: dict[str, str] = field(default_factory=lambda: dict(RULES))

    def to_dict(self) -> dict[str, Any]:
        """The report.json content (numbers only; nan as null)."""
        overall = self.latency.overall
        out: dict[str, Any] = _finite(
            {
                "detector": {
                    "name": self.identity.name,
                    "model_path": self.identity.model_path,
                    "model_sha256": self.identity.model_sha256,
                    "details": dict(self.identity.details),
                },
                "source": self.source,
                "table_5_1": self.scores.to_dict(),
                "table_5_2": [
                    {
                        "slip_type": c.key[0],
                        "speed": c.key[1],
                        "direction": c.key[2],
                        "curvature": c.key[3],
                        "slip_windows": c.slip_windows,
                        "static_windows": c.static_windows,
                        "f1": c.scores.f1,
                        "weighted_f1": c.scores.weighted_f1,
                    }
                    for c in self.conditions
                ],
                "table_5_3": {
                    "method": self.latency.method,
                    "trials": self.latency.trials,
                    "skipped": self.latency.skipped,
                    "rows": [
                        {"slip_type": r.key[0], "speed": r.key[1], "curvature": r.key[2]}
                        | {k: v for k, v in r.to_dict().items() if k != "key"}
                        for r in self.latency.rows
                    ],
                    "overall": {k: v for k, v in overall.to_dict().items() if k != "key"}
                    if overall
                    else None,
                },
                "inference": self.inference.to_dict(),
                "trace_trial": self.trace.trial_id if self.trace else None,
                "rules": self.rules,
            }
        )
        return out


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


# --- reading the dataset ----------------------------------------------------------------------


def _open_test_split(dataset: Path) -> WindowView:
    """The test split's windows (either npy layout, memory-mapped)."""
    try:
        return open_split(dataset, "test")
    except LabellerError as exc:
        raise EvaluationError(str(exc)) from exc


def read_card(dataset: Path) -> dict[str, Any]:
    """The dataset's card.json, refusing a dataset without test windows."""
    card_path = dataset / "card.json"
    if not card_path.is_file():
        raise EvaluationError(f"{dataset}: no card.json; is it a dataset written by `slipkit export`?")
    card: dict[str, Any] = json.loads(card_path.read_text("utf-8"))
    test = card.get("splits", {}).get("test", {})
    if not test.get("trials") or not sum(test.get("windows", {}).values()):
        raise EvaluationError(
            f"{dataset} has no test split (no test trials or windows); export it with a test "
            "fraction (--split) or a holdout."
        )
    if not (dataset / "npy" / "test" / "labels.npy").is_file():
        raise EvaluationError(f"{dataset}: the test split has no npy/ arrays; export it with the npy format.")
    return card


def dataset_sha256(dataset: Path) -> str:
    """The dataset's identity: the sha256 of its card.json (which lists every source trial's)."""
    return hashlib.sha256((dataset / "card.json").read_bytes()).hexdigest()


def _export_config(card: dict[str, Any]) -> ExportConfig:
    cfg = card["config"]
    return ExportConfig(
        label=LabelConfig(**cfg["label"]),
        window=WindowConfig(**cfg["window"]),
        resample_hz=cfg.get("resample_hz"),
    )


def check_input(detector: Detector, window: int) -> None:
    """Refuse a detector whose windows or channels are not the data's."""
    given = detector.input
    if given.window != window:
        raise ModelFileError(
            f"detector {detector.identity.name} reads windows of {given.window} samples; "
            f"the data's windows are {window} samples"
        )
    if tuple(given.channels) != tuple(range(N_CHANNELS)):
        raise ModelFileError(
            f"detector {detector.identity.name} reads channels {list(given.channels)}; "
            f"the data holds the {N_CHANNELS} barometers 0..{N_CHANNELS - 1}"
        )


# --- measuring --------------------------------------------------------------------------------


def predict_all(
    detector: Detector, count: int, windows: Any, batch: int, progress: ProgressHook | None = None
) -> F32:
    """Probabilities of `count` windows, `windows(slice)` giving each batch."""
    out = np.empty(count, dtype=np.float32)
    if progress:
        progress.start("scoring", (count + batch - 1) // batch)
    for start in range(0, count, batch):
        stop = min(count, start + batch)
        out[start:stop] = detector.predict(
            np.ascontiguousarray(windows(slice(start, stop)), dtype=np.float32)
        )
        if progress:
            progress.advance(f"{stop} windows")
    return out


def time_inference(detector: Detector, sample: F32, config: EvaluationConfig) -> InferenceTiming:
    """Batch-1 calls on each window of `sample` (after one warm-up), and one amortised batch."""
    if sample.shape[0] == 0:
        raise EvaluationError("no window to time the detector on")
    detector.predict(sample[:1])
    calls = []
    for k in range(min(config.timed_windows, sample.shape[0])):
        window = sample[k : k + 1]
        started = time.perf_counter_ns()
        detector.predict(window)
        calls.append(time.perf_counter_ns() - started)
    reps = np.resize(np.arange(sample.shape[0]), config.batch)
    batch = np.ascontiguousarray(sample[reps])
    times = []
    for _ in range(3):
        started = time.perf_counter_ns()
        detector.predict(batch)
        times.append(time.perf_counter_ns() - started)
    ms = np.asarray(calls, dtype=np.float64) / 1e6
    return InferenceTiming(
        p50_ms=float(np.percentile(ms, 50)),
        p99_ms=float(np.percentile(ms, 99)),
        batch_ms_per_window=statistics.median(times) / 1e6 / config.batch,
        batch=config.batch,
        calls=len(calls),
    )


def _timing_sample(windows: Any, count: int, config: EvaluationConfig) -> F32:
    rng = np.random.default_rng(config.seed)
    pick = np.sort(rng.choice(count, size=min(count, config.timed_windows), replace=False))
    return np.ascontiguousarray(windows(pick), dtype=np.float32)


def _direction_codes(velocity: npt.NDArray[np.float32] | None, n: int, label: LabelConfig) -> list[str]:
    if velocity is None:
        return ["any"] * n
    v = np.asarray(velocity, dtype=np.float64)
    kinds = direction_kind_codes(direction_class(v[:, 0], v[:, 1], label.slip_speed_mps))
    return [DIRECTION_KINDS[int(k)] for k in kinds]


def condition_keys(
    labels: npt.NDArray[np.int8],
    slip_type: npt.NDArray[np.int8],
    direction: Sequence[str],
    trial_index: npt.NDArray[np.int32],
    trial_conditions: dict[int, tuple[str, str]],  # trial -> (speed, curvature)
) -> tuple[list[tuple[str, ...]], list[tuple[str, ...]]]:
    """The Table 5.2 keys of each window: as a slip window, and as a static window's group."""
    slip_keys: list[tuple[str, ...]] = []
    static_keys: list[tuple[str, ...]] = []
    for i in range(labels.shape[0]):
        t = int(trial_index[i])
        speed, curvature = trial_conditions[t]
        slip_keys.append((SLIP_TYPES[int(slip_type[i])], speed, direction[i], curvature))
        static_keys.append((speed, curvature))
    return slip_keys, static_keys


def _trial_detections(samples: TrialSamples, outputs: OutputStream) -> tuple[list[Detection], int]:
    c = samples.conditions
    keys = [(SLIP_TYPES[int(k)], c.speed_bin, c.curvature) for k in samples.slip_type.tolist()]
    events = transitions(samples.stamp_ns, samples.labelled, samples.slip, keys)
    return detect(events, outputs), len(events)


def _window_trace(view: WindowView, probability: F32, rate_hz: float) -> Trace | None:
    """Without the source trials: the kept windows of the test trial with most windows, by end row
    (the labels of windows the balancing dropped are unknown, so they are gaps)."""
    trial_index = np.asarray(view.trial_index)
    if trial_index.shape[0] == 0 or rate_hz <= 0:
        return None
    trial = int(np.bincount(trial_index).argmax())
    rows = np.flatnonzero(trial_index == trial)
    rows = rows[np.argsort(np.asarray(view.end_row)[rows], kind="stable")]
    stamp = (np.asarray(view.end_row)[rows].astype(np.float64) * 1e9 / rate_hz).astype(np.int64)
    label = np.asarray(view.labels)[rows].astype(np.float64)
    outputs = OutputStream.of(stamp, probability[rows], np.zeros(rows.shape[0], dtype=np.int64))
    edges = int(np.count_nonzero((label[1:] == 1) & (label[:-1] == 0)))
    return Trace(view.trial_ids[trial], stamp, label, outputs, edges)


def _trace(samples: TrialSamples, outputs: OutputStream, count: int) -> Trace:
    label = np.where(samples.labelled, samples.slip.astype(np.float64), np.nan)
    return Trace(samples.conditions.trial_id, samples.stamp_ns, label, outputs, count)


def measure_latency(
    paths: Sequence[Path],
    detector: Detector,
    config: ExportConfig,
    *,
    outputs: OutputSource | None = None,
    method: str = "",
    loaded: dict[Path, TrialSamples] | None = None,
    progress: ProgressHook | None = None,
) -> tuple[Latency, Trace | None]:
    """Table 5.3 over trial files, and the trace of the one with most transitions."""
    source = outputs or offline_outputs
    how = method or (
        "offline: the detector slid over each trial's samples in order (a window ending at every "
        "sample, batch-1 calls), each output stamped with its last sample plus its measured inference time"
    )
    detections: list[Detection] = []
    best: Trace | None = None
    if progress:
        progress.start("latency", len(paths))
    for path in paths:
        samples = (loaded or {}).get(path) or load_samples(path, config)
        stream = source(path, samples, detector)
        found, count = _trial_detections(samples, stream)
        detections += found
        if best is None or count > best.transitions:
            best = _trace(samples, stream, count)
        if progress:
            progress.advance(path.name)
    rows, overall = latency_table(detections)
    return Latency(rows=rows, overall=overall, method=how, trials=len(paths)), best


def evaluate_dataset(
    dataset: Path,
    detector: Detector,
    *,
    trials_dir: Path | None = None,
    rate: float | None = 1.0,
    outputs: OutputSource | None = None,
    config: EvaluationConfig | None = None,
    progress: ProgressHook | None = None,
) -> Evaluation:
    """Score the dataset's test split; latency on its source trials found under `trials_dir`.

    `outputs` produces a detector's output stream over a trial (a replay at `rate`, which the
    caller binds; None computes it offline); without `trials_dir` latency is not measured.
    """
    config = config or EvaluationConfig()
    card = read_card(dataset)
    view = _open_test_split(dataset)
    check_input(detector, view.window)
    labels = np.asarray(view.labels, dtype=np.int8)
    probability = predict_all(detector, len(view), view.windows, config.batch, progress)
    guess = predicted(probability)
    export = _export_config(card)
    by_id = {t["trial_id"]: t for t in card["trials"]}
    conditions = {
        k: (by_id[tid]["conditions"]["speed"], by_id[tid]["conditions"]["curvature"])
        for k, tid in enumerate(view.trial_ids)
        if tid in by_id
    }
    direction = _direction_codes(view.slip, len(view), export.label)
    slip_keys, static_keys = condition_keys(
        labels,
        np.asarray(view.slip_type, dtype=np.int8),
        direction,
        np.asarray(view.trial_index, dtype=np.int32),
        conditions,
    )
    timing = time_inference(detector, _timing_sample(view.windows, len(view), config), config)
    test_trials = [t for t in card["trials"] if t["split"] == "test"]
    if trials_dir is None:
        latency = Latency([], None, "", 0, skipped="not measured: no --trials folder with the source trials")
        trace = _window_trace(view, probability, float(card["frame_rate_hz"]))
    else:
        wanted = {t["sha256"]: t["file"] for t in test_trials}
        found = find_by_sha(trials_dir, wanted)
        missing = [f"{file} ({sha[:12]})" for sha, file in wanted.items() if sha not in found]
        if missing:
            raise EvaluationError(
                f"{len(missing)} of the {len(wanted)} test trials are not under {trials_dir} (by sha256): "
                f"{', '.join(missing[:5])}"
            )
        paths = [found[t["sha256"]] for t in test_trials]
        latency, trace = measure_latency(
            paths, detector, export, outputs=outputs, method=_method(outputs, rate), progress=progress
        )
    source = {
        "kind": "dataset",
        "path": str(dataset),
        "dataset_sha256": dataset_sha256(dataset),
        "split": "test",
        "trials": [t["trial_id"] for t in test_trials],
    }
    return Evaluation(
        identity=detector.identity,
        source=source,
        scores=scores(labels, guess),
        conditions=per_condition(labels, guess, slip_keys, static_keys),
        inference=timing,
        latency=latency,
        trace=trace,
    )


def _method(outputs: OutputSource | None, rate: float | None) -> str:
    if outputs is None:
        return ""
    pace = "as fast as possible" if rate is None else f"at {rate:g}x real pace"
    return f"replayed {pace} through the recorder's sync loop and the live runner"


def evaluate_trials(
    paths: Sequence[Path],
    detector: Detector,
    *,
    rate: float | None = 1.0,
    outputs: OutputSource | None = None,
    export: ExportConfig | None = None,
    config: EvaluationConfig | None = None,
    progress: ProgressHook | None = None,
) -> Evaluation:
    """Score every valid window of the trial files (no balancing); latency on the same trials."""
    config = config or EvaluationConfig()
    export = export or ExportConfig()
    if not paths:
        raise EvaluationError("no trial files to evaluate")
    check_input(detector, export.window.length)
    if progress:
        progress.start("labelling", len(paths))
    loaded: dict[Path, TrialSamples] = {}
    for path in paths:
        loaded[path] = load_samples(path, export)
        if progress:
            progress.advance(path.name)
    width = export.window.length
    parts = [(k, s) for k, s in enumerate(loaded.values()) if s.window_ends.shape[0]]
    if not parts:
        raise EvaluationError(f"no valid window of {width} samples in any of the {len(paths)} trials")
    # The samples once (N x 6), windows cut per batch: memory grows with samples, not x window.
    counts = np.concatenate([s.counts for s in loaded.values()])
    offsets = np.cumsum([0, *(s.counts.shape[0] for s in loaded.values())])
    ends = np.concatenate([s.window_ends + offsets[k] for k, s in parts]).astype(np.int64)
    labels = np.concatenate([s.slip[s.window_ends] for _, s in parts]).astype(np.int8)
    kinds = np.concatenate([s.slip_type[s.window_ends] for _, s in parts]).astype(np.int8)
    direction = [DIRECTION_KINDS[int(d)] for _, s in parts for d in s.direction_kind[s.window_ends]]
    trial_index = np.concatenate(
        [np.full(s.window_ends.shape[0], k, dtype=np.int32) for k, s in parts]
    ).astype(np.int32)
    conditions = {k: (s.conditions.speed_bin, s.conditions.curvature) for k, s in parts}

    def batch_of(index: slice | npt.NDArray[np.int64]) -> F32:
        return gather(counts, ends[index], width).astype(np.float32)

    probability = predict_all(detector, ends.shape[0], batch_of, config.batch, progress)
    guess = predicted(probability)
    slip_keys, static_keys = condition_keys(labels, kinds, direction, trial_index, conditions)
    timing = time_inference(detector, _timing_sample(batch_of, ends.shape[0], config), config)
    latency, trace = measure_latency(
        list(paths),
        detector,
        export,
        outputs=outputs,
        method=_method(outputs, rate),
        loaded=loaded,
        progress=progress,
    )
    source = {
        "kind": "trials",
        "paths": [str(p) for p in paths],
        "trials": [{"trial_id": s.conditions.trial_id, "sha256": sha256_file(p)} for p, s in loaded.items()],
    }
    return Evaluation(
        identity=detector.identity,
        source=source,
        scores=scores(labels, guess),
        conditions=per_condition(labels, guess, slip_keys, static_keys),
        inference=timing,
        latency=latency,
        trace=trace,
    )
