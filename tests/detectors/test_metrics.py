"""The evaluation's figures against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detectors.metrics import (
    Confusion,
    OutputStream,
    detect,
    latency_table,
    per_condition,
    registered,
    scores,
    transitions,
)


def test_scores_match_a_hand_computed_example() -> None:
    # TP 2, FN 2, FP 1, TN 1. Slip: P 2/3, R 1/2, F1 4/7. No slip: P 1/3, R 1/2, F1 2/5.
    s = scores([1, 1, 1, 1, 0, 0], [1, 1, 0, 0, 1, 0])
    assert s.confusion == Confusion(tp=2, fp=1, fn=2, tn=1)
    assert s.accuracy == pytest.approx(0.5)
    assert (s.precision, s.recall, s.f1) == pytest.approx((2 / 3, 1 / 2, 4 / 7))
    assert s.weighted_precision == pytest.approx((4 * 2 / 3 + 2 * 1 / 3) / 6)  # 5/9
    assert s.weighted_recall == pytest.approx(0.5)
    assert s.weighted_f1 == pytest.approx(18 / 35)


def test_a_class_without_support_counts_zero_and_weighs_nothing() -> None:
    s = scores([0, 0, 0], [0, 0, 0])
    assert (s.precision, s.recall, s.f1) == (0.0, 0.0, 0.0)
    assert (s.accuracy, s.weighted_precision, s.weighted_recall, s.weighted_f1) == (1.0, 1.0, 1.0, 1.0)
    everything_slip = scores([0, 0, 1, 1], [1, 1, 1, 1])  # no-slip precision 0/0 -> 0
    assert everything_slip.precision == pytest.approx(0.5)
    assert everything_slip.weighted_precision == pytest.approx(0.25)  # (2 x 0.5 + 2 x 0) / 4
    assert everything_slip.weighted_f1 == pytest.approx((2 * (2 / 3) + 0) / 4)


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match="shape"):
        scores([1, 0], [1])


def test_per_condition_scores_each_cell_against_its_groups_static_windows() -> None:
    labels = [1, 1, 1, 0, 0, 0]
    guess = [1, 0, 1, 1, 0, 0]
    slip_keys = (
        [("translation", "5cmps", "primary", "planar")] * 2
        + [("rotation", "1radps", "none", "planar")]
        + [("none", "", "none", "")] * 3
    )
    static_keys = [("", "")] * 3 + [("5cmps", "planar"), ("5cmps", "planar"), ("1radps", "planar")]
    rows = {r.key: r for r in per_condition(labels, guess, slip_keys, static_keys)}
    translation = rows[("translation", "5cmps", "primary", "planar")]
    # positives: 1 hit, 1 miss; negatives of 5cmps/planar: 1 false alarm, 1 correct.
    assert translation.scores.confusion == Confusion(tp=1, fp=1, fn=1, tn=1)
    assert (translation.slip_windows, translation.static_windows) == (2, 2)
    rotation = rows[("rotation", "1radps", "none", "planar")]
    assert rotation.scores.confusion == Confusion(tp=1, fp=0, fn=0, tn=1)
    assert rotation.scores.f1 == 1.0
    assert len(rows) == 2


def test_registered_needs_two_consecutive_slip_outputs() -> None:
    out = registered([0.6, 0.4, 0.7, 0.8, 0.2, 0.9, 0.9, 0.5, 0.49])
    assert out.tolist() == [False, False, False, True, False, False, True, True, False]
    assert registered([0.9]).tolist() == [False]
    assert registered([]).tolist() == []


def _labels(n: int, slips: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    stamp = 1_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    slip = np.zeros(n, dtype=np.bool_)
    for start, stop in slips:
        slip[start:stop] = True
    return stamp, np.ones(n, dtype=np.bool_), slip


def test_transitions_are_static_to_slip_edges_of_labelled_samples() -> None:
    stamp, labelled, slip = _labels(100, [(0, 10), (30, 50), (70, 80)])
    labelled[69] = False  # the slip at 70 follows an unlabelled sample: no static->slip edge
    keys = [("translation", "5cmps", "planar")] * 100
    events = transitions(stamp, labelled, slip, keys)
    assert [(e.onset_ns, e.end_ns) for e in events] == [(int(stamp[30]), int(stamp[50]))]


def test_latency_is_the_injected_delay_and_an_undetected_slip_is_a_miss() -> None:
    n, period = 400, 10_000_000
    stamp, labelled, slip = _labels(n, [(50, 120), (200, 260), (300, 320)])
    keys = [("translation", "5cmps", "planar")] * n
    keys[200:260] = [("rotation", "1radps", "planar")] * 60
    delay = {50: 7, 200: 12}  # samples after onset the detector first answers slip; 300: never
    probability = np.full(n, 0.1, dtype=np.float32)
    for onset, d in delay.items():
        probability[onset + d : onset + 40] = 0.9
    inference_ns = np.full(n, 1_500_000, dtype=np.int64)
    stream = OutputStream.of(stamp, probability, inference_ns)
    found = detect(transitions(stamp, labelled, slip, keys), stream)
    # registered on the second slip output: (d + 1) periods after onset, plus the inference time.
    expected = [(d + 1) * period + 1_500_000 for d in delay.values()]
    assert [f.latency_ns for f in found] == [*expected, None]
    rows, overall = latency_table(found)
    assert [r.key for r in rows] == [("rotation", "1radps", "planar"), ("translation", "5cmps", "planar")]
    assert rows[0].mean_ms == pytest.approx(expected[1] / 1e6)
    assert (rows[1].transitions, rows[1].detected, rows[1].missed) == (2, 1, 1)
    assert overall.mean_ms == pytest.approx(np.mean(expected) / 1e6)
    assert overall.p90_ms == pytest.approx(np.percentile(np.array(expected) / 1e6, 90))
    assert (overall.transitions, overall.missed) == (3, 1)


def test_a_slip_already_registered_at_onset_counts_from_the_onset() -> None:
    stamp, labelled, slip = _labels(100, [(40, 60)])
    probability = np.where(np.arange(100) >= 35, 0.9, 0.1)  # a false alarm that runs into the slip
    stream = OutputStream.of(stamp, probability, np.zeros(100, dtype=np.int64))
    (found,) = detect(transitions(stamp, labelled, slip, [("t", "s", "c")] * 100), stream)
    assert found.latency_ns == 0


def test_a_detection_after_the_slip_ended_is_a_miss() -> None:
    stamp, labelled, slip = _labels(100, [(40, 45)])
    probability = np.where(np.arange(100) >= 46, 0.9, 0.1)
    stream = OutputStream.of(stamp, probability, np.zeros(100, dtype=np.int64))
    (found,) = detect(transitions(stamp, labelled, slip, [("t", "s", "c")] * 100), stream)
    assert found.latency_ns is None
    _, overall = latency_table([found])
    assert overall.missed == 1 and math.isnan(overall.mean_ms)
