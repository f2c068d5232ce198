"""The thesis's detector figures on plain arrays: classification scores, per condition, latency.

Classification (Tables 5.1 and 5.2) scores windows: a window is predicted slip when the detector's
probability is at least `THRESHOLD`. The "weighted" figures average each class's precision, recall
and F1 weighted by the class's support (as scikit-learn's `average="weighted"`; a ratio whose
denominator is zero counts as 0). Detection latency (Table 5.3) works on a stream of outputs, one
per sample: a slip is *registered* once `CONSECUTIVE` outputs in a row are at least `THRESHOLD`
(the rule of the thesis's robot tests); the latency of a static→slip transition in the labels is
the time from its first slip sample until a registered output became available (the output's
stamp plus its inference time). A transition whose slip ends before anything is registered is a
miss, reported apart from the latencies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

THRESHOLD = 0.5
CONSECUTIVE = 2

I64 = npt.NDArray[np.int64]
Key = tuple[str, ...]


def _ratio(num: float, den: float) -> float:
    return num / den if den else 0.0


def _f1(precision: float, recall: float) -> float:
    return _ratio(2 * precision * recall, precision + recall)


@dataclass(frozen=True, slots=True)
class Confusion:
    """Window counts of the slip class: true/false positives and negatives."""

    tp: int
    fp: int
    fn: int
    tn: int

    @classmethod
    def of(cls, labels: npt.ArrayLike, predicted: npt.ArrayLike) -> Confusion:
        """Counts from true labels and predictions (1 slip, 0 no slip)."""
        y = np.asarray(labels).astype(np.bool_)
        p = np.asarray(predicted).astype(np.bool_)
        if y.shape != p.shape:
            raise ValueError(f"labels {y.shape} and predictions {p.shape} differ in shape")
        return cls(
            tp=int(np.count_nonzero(y & p)),
            fp=int(np.count_nonzero(~y & p)),
            fn=int(np.count_nonzero(y & ~p)),
            tn=int(np.count_nonzero(~y & ~p)),
        )

    def __add__(self, other: Confusion) -> Confusion:
        return Confusion(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    @property
    def total(self) -> int:
        """Windows counted."""
        return self.tp + self.fp + self.fn + self.tn


@dataclass(frozen=True, slots=True)
class Scores:
    """Table 5.1's figures: the slip class's and the support-weighted ones."""

    confusion: Confusion
    accuracy: float
    precision: float  # of the slip class
    recall: float
    f1: float
    weighted_precision: float
    weighted_recall: float  # equals the accuracy (each class's recall weighted by its support)
    weighted_f1: float

    def to_dict(self) -> dict[str, float | int]:
        """Flat JSON-ready figures."""
        c = self.confusion
        return {
            "windows": c.total,
            "tp": c.tp,
            "fp": c.fp,
            "fn": c.fn,
            "tn": c.tn,
            "accuracy": self.accuracy,
            "precision": self.precision,
            "recall": self.recall,
            "f1": self.f1,
            "weighted_precision": self.weighted_precision,
            "weighted_recall": self.weighted_recall,
            "weighted_f1": self.weighted_f1,
        }


def scores_of(c: Confusion) -> Scores:
    """The figures of a confusion count."""
    precision = (_ratio(c.tp, c.tp + c.fp), _ratio(c.tn, c.tn + c.fn))  # slip, no slip
    recall = (_ratio(c.tp, c.tp + c.fn), _ratio(c.tn, c.tn + c.fp))
    f1 = (_f1(precision[0], recall[0]), _f1(precision[1], recall[1]))
    support = (c.tp + c.fn, c.tn + c.fp)

    def weighted(values: tuple[float, float]) -> float:
        return _ratio(values[0] * support[0] + values[1] * support[1], c.total)

    return Scores(
        confusion=c,
        accuracy=_ratio(c.tp + c.tn, c.total),
        precision=precision[0],
        recall=recall[0],
        f1=f1[0],
        weighted_precision=weighted(precision),
        weighted_recall=weighted(recall),
        weighted_f1=weighted(f1),
    )


def scores(labels: npt.ArrayLike, predicted: npt.ArrayLike) -> Scores:
    """Table 5.1's figures from true labels and predictions (1 slip, 0 no slip)."""
    return scores_of(Confusion.of(labels, predicted))


def predicted(probability: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """A window's prediction: slip when its probability is at least THRESHOLD."""
    return np.asarray(probability) >= THRESHOLD


# --- Table 5.2: F1 per condition -------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ConditionScores:
    """One row of Table 5.2: (slip type, speed, direction, curvature) and its scores."""

    key: Key
    slip_windows: int
    static_windows: int
    scores: Scores


def per_condition(
    labels: npt.ArrayLike, predicted: npt.ArrayLike, slip_keys: Sequence[Key], static_keys: Sequence[Key]
) -> list[ConditionScores]:
    """Scores per condition cell (Table 5.2 shape).

    A slip window belongs to the cell `slip_keys[i]` = (slip type, speed, direction, curvature) of
    its own slip; a static window has no slip type or direction of its own, so `static_keys[i]` =
    (speed, curvature) of its trial and it counts as a negative of every cell of that group. So
    each cell scores the detection of its slip against the static periods of trials of the same
    speed and surface. A group with static windows but no slip gets a row of slip type "none".
    """
    y = np.asarray(labels).astype(np.bool_)
    p = np.asarray(predicted).astype(np.bool_)
    positives: dict[Key, Confusion] = {}
    negatives: dict[Key, Confusion] = {}
    zero = Confusion(0, 0, 0, 0)
    for i in range(y.shape[0]):
        if y[i]:
            hit = bool(p[i])
            key = slip_keys[i]
            positives[key] = positives.get(key, zero) + Confusion(int(hit), 0, int(not hit), 0)
        else:
            hit = bool(p[i])
            group = static_keys[i]
            negatives[group] = negatives.get(group, zero) + Confusion(0, int(hit), 0, int(not hit))
    rows = []
    groups_with_slip = set()
    for key, pos in positives.items():
        group = (key[1], key[3])
        groups_with_slip.add(group)
        neg = negatives.get(group, zero)
        rows.append(ConditionScores(key, pos.tp + pos.fn, neg.fp + neg.tn, scores_of(pos + neg)))
    for group, neg in negatives.items():
        if group not in groups_with_slip:
            key = ("none", group[0], "none", group[1])
            rows.append(ConditionScores(key, 0, neg.fp + neg.tn, scores_of(neg)))
    return sorted(rows, key=lambda r: r.key)


# --- Table 5.3: detection latency ------------------------------------------------------------


def registered(probability: npt.ArrayLike, consecutive: int = CONSECUTIVE) -> npt.NDArray[np.bool_]:
    """The detection rule over a stream of outputs: slip once `consecutive` in a row are slip."""
    hits = predicted(probability).astype(np.int64)
    if hits.shape[0] == 0:
        return np.zeros(0, dtype=np.bool_)
    run = np.zeros(hits.shape[0] + 1, dtype=np.int64)
    run[1:] = np.cumsum(hits)
    # Rows where the last `consecutive` outputs are all slip: a window sum over the cumulative sum.
    out = np.zeros(hits.shape[0], dtype=np.bool_)
    k = consecutive
    if hits.shape[0] >= k:
        out[k - 1 :] = (run[k:] - run[:-k]) == k
    return out


@dataclass(frozen=True, slots=True)
class Transition:
    """A static→slip transition of the labels: its first slip sample and where that slip ends."""

    onset_ns: int  # stamp of the first slip sample
    end_ns: int  # stamp of the first sample after it that is not labelled slip (or after the last)
    key: Key  # (slip type, speed, curvature)


def transitions(
    stamp_ns: npt.ArrayLike, labelled: npt.ArrayLike, slip: npt.ArrayLike, keys: Sequence[Key]
) -> list[Transition]:
    """The static→slip transitions of one trial's per-sample labels.

    A transition is a labelled slip sample right after a labelled static one (a slip that starts
    where the labels start, after a gap in contact, has no static→slip edge and is not one).
    `keys[i]` is the condition of sample i (its slip type, the trial's speed and curvature).
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    ok = np.asarray(labelled).astype(np.bool_)
    s = np.asarray(slip).astype(np.bool_) & ok
    static = ok & ~s
    onsets = np.flatnonzero(s[1:] & static[:-1]) + 1
    out = []
    not_slip = np.flatnonzero(~s)
    for row in onsets.tolist():
        after = not_slip[np.searchsorted(not_slip, row) :]
        end_ns = int(t[after[0]]) if after.shape[0] else int(t[-1]) + 1
        out.append(Transition(onset_ns=int(t[row]), end_ns=end_ns, key=keys[row]))
    return out


@dataclass(frozen=True, slots=True)
class OutputStream:
    """A detector's outputs over one trial: one per window, in time order."""

    stamp_ns: I64  # the window's last sample
    probability: npt.NDArray[np.float32]
    slip: npt.NDArray[np.bool_]  # after the detection rule (`registered`)
    inference_ns: I64

    @classmethod
    def of(
        cls, stamp_ns: npt.ArrayLike, probability: npt.ArrayLike, inference_ns: npt.ArrayLike
    ) -> OutputStream:
        """A stream whose `slip` is the detection rule applied to `probability`."""
        prob = np.asarray(probability, dtype=np.float32)
        return cls(
            stamp_ns=np.asarray(stamp_ns, dtype=np.int64),
            probability=prob,
            slip=registered(prob),
            inference_ns=np.asarray(inference_ns, dtype=np.int64),
        )


@dataclass(frozen=True, slots=True)
class Detection:
    """A transition and when the detector registered it (None: a miss)."""

    transition: Transition
    latency_ns: int | None


def detect(events: Sequence[Transition], outputs: OutputStream) -> list[Detection]:
    """The latency of each transition: its first registered output with onset <= stamp < end.

    The output becomes available `inference_ns` after its window's last sample, so that time is
    part of the latency. A transition with no registered output before its slip ends is a miss.
    """
    flagged = np.flatnonzero(outputs.slip)
    stamps = outputs.stamp_ns[flagged]
    out = []
    for event in events:
        k = int(np.searchsorted(stamps, event.onset_ns, side="left"))
        if k < stamps.shape[0] and stamps[k] < event.end_ns:
            row = flagged[k]
            ready = int(outputs.stamp_ns[row]) + int(outputs.inference_ns[row])
            out.append(Detection(event, ready - event.onset_ns))
        else:
            out.append(Detection(event, None))
    return out


@dataclass(frozen=True, slots=True)
class LatencyRow:
    """One row of Table 5.3: latency figures in milliseconds over the detected transitions."""

    key: Key
    transitions: int
    detected: int
    missed: int
    mean_ms: float
    median_ms: float
    p90_ms: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {
            "key": list(self.key),
            "transitions": self.transitions,
            "detected": self.detected,
            "missed": self.missed,
            "mean_ms": self.mean_ms,
            "median_ms": self.median_ms,
            "p90_ms": self.p90_ms,
        }


def _row(key: Key, detections: Sequence[Detection]) -> LatencyRow:
    ms = np.array([d.latency_ns for d in detections if d.latency_ns is not None], dtype=np.float64) / 1e6
    nan = float("nan")
    return LatencyRow(
        key=key,
        transitions=len(detections),
        detected=int(ms.shape[0]),
        missed=len(detections) - int(ms.shape[0]),
        mean_ms=float(ms.mean()) if ms.shape[0] else nan,
        median_ms=float(np.median(ms)) if ms.shape[0] else nan,
        p90_ms=float(np.percentile(ms, 90)) if ms.shape[0] else nan,
    )


def latency_table(detections: Sequence[Detection]) -> tuple[list[LatencyRow], LatencyRow]:
    """Table 5.3: one row per condition (slip type, speed, curvature), and the overall row."""
    cells: dict[Key, list[Detection]] = {}
    for d in detections:
        cells.setdefault(d.transition.key, []).append(d)
    rows = [_row(key, cells[key]) for key in sorted(cells)]
    return rows, _row(("all",), detections)
