"""A live detector's answers in the viewer: a lane beside the true label, offline and live, with
the recorded values at their samples; a trial without answers has no such lane."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped]
import pytest
from rerun.chunk import RrdReader

from schemas import topics
from schemas.detection import DetectorOutputRows
from schemas.metadata import DetectorInfo
from schemas.trial import TrialReader
from schemas.types import message_class
from schemas.writer import TrialWriter
from sim.synthetic_maneuver import Script, messages, script, trial_info
from tests.viewer.conftest import rows_by_entity
from viewer import LiveView, LiveViewConfig, LogOptions, read_trial, save_trial, trial_blueprint
from viewer import entities as ent
from viewer.blueprint import DETECTOR_VIEW
from viewer.output import blueprint_for

START_NS = 1_800_000_000_000_000_000
WINDOW = 10


def view_names(rrd: Path) -> set[str]:
    """The display names of the views in an .rrd's (or .rbl's) blueprint."""
    reader = RrdReader(rrd)
    names: set[str] = set()
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            for column in batch.schema.names:
                if column.endswith(":display_name"):
                    names.update(str(v) for v in batch.column(column).flatten().to_pylist())
    return names


def column(rrd: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sample index, scalar) of one series entity, in sample order."""
    samples, values = [], []
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            samples.append(batch.column("sample").to_numpy())
            scalars = [c for c in batch.schema.names if c.endswith("Scalars:scalars")]
            values.append(pa.concat_arrays([batch.column(scalars[0]).flatten()]).to_numpy())
    s, v = np.concatenate(samples), np.concatenate(values)
    order = np.argsort(s, kind="stable")
    return s[order], v[order]


def probability_of(seq: np.ndarray) -> np.ndarray:
    return ((seq % 37) / 36.0).astype(np.float32)


@pytest.fixture(scope="module")
def detected(trial: tuple[Path, Script], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The synthetic trial again, with a detector's answer for every sample from the window-th on."""
    source, _ = trial
    path = tmp_path_factory.mktemp("detected") / "detected.mcap"
    with TrialReader(source) as reader:
        sync = list(reader.messages(topics.SYNC_SAMPLE))
        info = reader.trial
    cls = message_class("slipkit_msgs/msg/DetectorOutput")
    record = DetectorInfo(name="probe", window=WINDOW, rule="slip once 2 consecutive outputs are >= 0.5")
    with TrialWriter(path, trial=info, records=[record]) as writer:
        for _, m in sync:
            writer.write(topics.SYNC_SAMPLE, m, m.stamp_ns)
            if m.seq >= WINDOW - 1:
                p = float(probability_of(np.asarray(m.seq))[()])
                answer = cls(header=m.header, sync_seq=m.seq, probability=p, slip=p >= 0.5, inference_ns=1000)
                writer.write(topics.DETECTOR_OUTPUT, answer, m.stamp_ns)
    return path


def test_a_trial_with_answers_shows_them_beside_the_label(detected: Path, tmp_path: Path) -> None:
    out = tmp_path / "detected.rrd"
    viewed = save_trial(detected, out)
    rows = rows_by_entity(out)
    n = rows[ent.SLIP_SERIES]
    assert rows[ent.DETECTOR_PROBABILITY] == rows[ent.DETECTOR_SLIP] == n - (WINDOW - 1)
    assert viewed.summary is not None and viewed.summary.rows[ent.DETECTOR_PROBABILITY] == n - (WINDOW - 1)
    sample, probability = column(out, ent.DETECTOR_PROBABILITY)
    np.testing.assert_array_equal(sample, np.arange(WINDOW - 1, n))
    np.testing.assert_allclose(probability, probability_of(sample), rtol=1e-6)
    _, slip = column(out, ent.DETECTOR_SLIP)
    np.testing.assert_array_equal(slip, (probability_of(sample) >= 0.5).astype(float))
    assert DETECTOR_VIEW in view_names(out)


def test_a_trial_without_answers_has_no_detector_lane(trial: tuple[Path, Script], tmp_path: Path) -> None:
    out = tmp_path / "plain.rrd"
    save_trial(trial[0], out)
    assert not {ent.DETECTOR_PROBABILITY, ent.DETECTOR_SLIP} & set(rows_by_entity(out))
    names = view_names(out)
    assert "Slip label" in names and DETECTOR_VIEW not in names


def test_the_blueprint_has_the_lane_only_when_asked(tmp_path: Path) -> None:
    trial_blueprint(detector=True).save("probe", tmp_path / "with.rbl")
    trial_blueprint().save("probe", tmp_path / "without.rbl")
    assert DETECTOR_VIEW in view_names(tmp_path / "with.rbl")
    assert DETECTOR_VIEW not in view_names(tmp_path / "without.rbl")


def test_the_live_view_shows_the_answers_as_they_come(tmp_path: Path) -> None:
    out = tmp_path / "live.rrd"
    n = 200
    config = LiveViewConfig(sink="save", save_path=out, trial=trial_info("live"), batch_interval_s=0.01,
                            detector=True, wall_offset_ns=0)  # fmt: skip
    samples: list[Any] = [sync for _, sync, _ in list(messages(script(), START_NS))[:n]]
    with LiveView(config) as view:
        assert view.wait_ready(10.0)
        for sync in samples:
            view.offer(sync)
            if sync.seq >= WINDOW - 1:
                seq = np.asarray([sync.seq], dtype=np.int64)
                p = probability_of(seq)
                view.offer_detector(DetectorOutputRows(sync_seq=seq, stamp_ns=np.asarray([sync.stamp_ns]),
                                                       probability=p, slip=p >= 0.5,
                                                       inference_ns=np.zeros(1, np.int64)))  # fmt: skip
    view.stop(timeout_s=10.0)
    assert view.dropped == 0
    rows = rows_by_entity(out)
    assert rows[ent.DETECTOR_PROBABILITY] == rows[ent.DETECTOR_SLIP] == n - (WINDOW - 1)
    sample, probability = column(out, ent.DETECTOR_PROBABILITY)
    np.testing.assert_allclose(probability, probability_of(sample), rtol=1e-6)
    assert DETECTOR_VIEW in view_names(out)


def test_trials_viewed_together_share_the_lane_if_any_has_answers(
    trial: tuple[Path, Script], detected: Path, tmp_path: Path
) -> None:
    plain, with_answers = read_trial(trial[0]), read_trial(detected)
    assert not plain.has_detector and with_answers.has_detector
    blueprint_for(LogOptions(), plain, detector=True).save("probe", tmp_path / "shared.rbl")
    blueprint_for(LogOptions(), plain).save("probe", tmp_path / "plain.rbl")
    assert DETECTOR_VIEW in view_names(tmp_path / "shared.rbl")
    assert DETECTOR_VIEW not in view_names(tmp_path / "plain.rbl")
