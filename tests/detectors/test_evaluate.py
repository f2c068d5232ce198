"""Evaluation of a trivial detector on a dataset exported from synthetic trials."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from detectors.errors import EvaluationError, ModelFileError
from detectors.evaluate import EvaluationConfig, evaluate_dataset, evaluate_trials
from detectors.metrics import OutputStream
from detectors.report import OUTPUT_PNG, REPORT_JSON, REPORT_MD, write_report
from detectors.trialrun import TrialSamples, find_by_sha, load_samples, offline_outputs
from labeller.config import ExportConfig
from labeller.windows import gather
from tests.detectors.conftest import PERIOD_NS, ROTATE_START, SLIDE_START
from tests.detectors.tiny import VarianceDetector

FAST = EvaluationConfig(timed_windows=20, batch=64)


def test_classification_matches_an_independent_count(eval_dataset: Path) -> None:
    detector = VarianceDetector()
    result = evaluate_dataset(eval_dataset, detector, config=FAST)
    folder = eval_dataset / "npy" / "test"
    # the export's default layout, read by hand: the split's samples once, each window's first row
    samples, starts = np.load(folder / "samples_counts.npy"), np.load(folder / "window_start.npy")
    windows = samples[starts[:, None] + np.arange(detector.input.window)]
    labels = np.load(folder / "labels.npy").astype(bool)
    guess = detector.predict(windows) >= 0.5
    c = result.scores.confusion
    assert (c.tp, c.fp, c.fn, c.tn) == (
        int((labels & guess).sum()),
        int((~labels & guess).sum()),
        int((labels & ~guess).sum()),
        int((~labels & ~guess).sum()),
    )
    card = json.loads((eval_dataset / "card.json").read_text())
    assert c.total == sum(card["splits"]["test"]["windows"].values())
    # Every slip window is in exactly one Table 5.2 cell.
    assert sum(r.slip_windows for r in result.conditions) == int(labels.sum())
    assert {r.key[0] for r in result.conditions} == {"translation", "rotation"}
    assert result.latency.overall is None and "no --trials" in result.latency.skipped
    assert result.trace is not None  # drawn from the test windows instead
    assert result.inference.calls == FAST.timed_windows


def test_latency_is_measured_from_the_labelled_transitions(eval_dataset: Path, eval_trials: Path) -> None:
    delay = {SLIDE_START: 6, ROTATE_START: 15}  # samples until the stand-in output answers slip
    inference_ns = 2_000_000

    def delayed(path: Path, samples: TrialSamples, detector: object) -> OutputStream:
        del path, detector
        probability = np.full(samples.stamp_ns.shape[0], 0.1, dtype=np.float32)
        for onset, d in delay.items():
            probability[onset + d : onset + 150] = 0.9
        return OutputStream.of(samples.stamp_ns, probability, np.full(probability.shape, inference_ns))

    result = evaluate_dataset(
        eval_dataset, VarianceDetector(), trials_dir=eval_trials, outputs=delayed, config=FAST
    )
    expected_ms = {onset: ((d + 1) * PERIOD_NS + inference_ns) / 1e6 for onset, d in delay.items()}
    lat = result.latency
    assert lat.trials == 2 and lat.overall is not None
    assert (lat.overall.transitions, lat.overall.missed) == (4, 0)  # two slips in each test trial
    by_type = {r.key[0]: r for r in lat.rows}
    assert by_type["translation"].mean_ms == pytest.approx(expected_ms[SLIDE_START])
    assert by_type["rotation"].mean_ms == pytest.approx(expected_ms[ROTATE_START])
    assert lat.overall.mean_ms == pytest.approx(np.mean(list(expected_ms.values())))
    assert "replayed" in lat.method
    assert result.trace is not None and result.trace.transitions == 2


def test_offline_outputs_answer_every_window_ending_at_a_sample(eval_trials: Path) -> None:
    path = sorted(eval_trials.glob("*.mcap"))[0]
    samples = load_samples(path, ExportConfig())
    detector = VarianceDetector()
    stream = offline_outputs(path, samples, detector)
    n = samples.stamp_ns.shape[0]
    ends = np.arange(99, n)
    assert stream.stamp_ns.tolist() == samples.stamp_ns[ends].tolist()
    expected = detector.predict(gather(samples.counts, ends, 100).astype(np.float32))
    np.testing.assert_allclose(stream.probability, expected, rtol=1e-6)
    assert (stream.inference_ns > 0).all()


def test_offline_latency_of_the_trivial_detector(eval_dataset: Path, eval_trials: Path) -> None:
    result = evaluate_dataset(eval_dataset, VarianceDetector(), trials_dir=eval_trials, config=FAST)
    lat = result.latency
    assert lat.overall is not None and lat.overall.transitions == 4
    assert "offline" in lat.method
    for row in lat.rows:  # a registered slip is never earlier than two outputs after the onset
        assert row.detected == 0 or row.mean_ms >= 10.0


def test_trials_are_found_by_sha256_whatever_their_name(eval_trials: Path, tmp_path: Path) -> None:
    source = sorted(eval_trials.glob("*.mcap"))[2]
    (tmp_path / "deep").mkdir()
    renamed = tmp_path / "deep" / "renamed.mcap"
    shutil.copy(source, renamed)
    from labeller.sources import sha256_file

    sha = sha256_file(source)
    assert find_by_sha(tmp_path, {sha: source.name}) == {sha: renamed}


def test_missing_test_trials_are_one_error(eval_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(EvaluationError, match="2 of the 2 test trials are not under"):
        evaluate_dataset(eval_dataset, VarianceDetector(), trials_dir=tmp_path, config=FAST)


def test_a_dataset_without_test_split_is_refused(no_test_dataset: Path) -> None:
    with pytest.raises(EvaluationError, match="has no test split"):
        evaluate_dataset(no_test_dataset, VarianceDetector(), config=FAST)


def test_a_detector_for_other_windows_is_refused(eval_dataset: Path) -> None:
    with pytest.raises(ModelFileError, match="windows of 50 samples"):
        evaluate_dataset(eval_dataset, VarianceDetector(window=50), config=FAST)


def test_trials_input_scores_every_valid_window(eval_trials: Path, eval_dataset: Path) -> None:
    paths = sorted(eval_trials.glob("*.mcap"))
    result = evaluate_trials(paths, VarianceDetector(), config=FAST)
    card = json.loads((eval_dataset / "card.json").read_text())
    valid = sum(sum(t["windows_before_balance"].values()) for t in card["trials"])
    slip = sum(t["windows_before_balance"]["slip"] for t in card["trials"])
    assert result.scores.confusion.total == valid
    assert result.scores.confusion.tp + result.scores.confusion.fn == slip
    assert result.latency.overall is not None and result.latency.overall.transitions == 8


def test_report_files_hold_the_numbers(eval_dataset: Path, eval_trials: Path, tmp_path: Path) -> None:
    main = evaluate_dataset(eval_dataset, VarianceDetector(), trials_dir=eval_trials, config=FAST)
    baseline = evaluate_dataset(eval_dataset, VarianceDetector(scale=0.5), config=FAST)
    written = write_report(tmp_path / "report", main, [baseline])
    assert {p.name for p in written} == {REPORT_MD, REPORT_JSON, OUTPUT_PNG}
    data = json.loads((tmp_path / "report" / REPORT_JSON).read_text())
    assert data["table_5_1"]["weighted_f1"] == pytest.approx(main.scores.weighted_f1)
    assert data["table_5_1"]["tp"] == main.scores.confusion.tp
    assert data["baselines"][0]["table_5_1"]["f1"] == pytest.approx(baseline.scores.f1)
    assert main.latency.overall is not None
    assert data["table_5_3"]["overall"]["transitions"] == main.latency.overall.transitions
    assert data["inference"]["p99_ms"] == pytest.approx(main.inference.p99_ms)
    assert data["source"]["dataset_sha256"] == main.source["dataset_sha256"]
    text = (tmp_path / "report" / REPORT_MD).read_text()
    assert f"{100 * main.scores.weighted_f1:.1f}" in text
    assert f"{100 * baseline.scores.weighted_f1:.1f}" in text
    assert "2 consecutive outputs" in text
    assert (tmp_path / "report" / OUTPUT_PNG).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_report_path_that_is_a_file_is_refused(eval_dataset: Path, tmp_path: Path) -> None:
    main = evaluate_dataset(eval_dataset, VarianceDetector(), config=FAST)
    (tmp_path / "taken").write_text("x")
    with pytest.raises(EvaluationError, match="not a directory"):
        write_report(tmp_path / "taken", main)
