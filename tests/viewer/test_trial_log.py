"""A trial saved as .rrd loads back with rerun's own reader: entities, row counts, values."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped]
import pytest
from rerun.chunk import RrdReader

from labeller.augment import to_image
from schemas.topics import SYNC_SAMPLE
from schemas.trial import TrialReader
from sim.synthetic_maneuver import SCRIPT, Script
from tests.viewer.conftest import rows_by_entity, static_entities
from viewer import APPLICATION_ID, LogOptions, save_trial
from viewer import entities as ent

PER_SAMPLE = (
    ent.PRESSURE_KPA, ent.TAXELS, ent.SPEED, ent.OMEGA, ent.FORCE_MEASURED, ent.SLIP_SERIES, ent.TCP,
)  # fmt: skip


def _column(path: Path, entity: str, component: str) -> pa.Array:
    """The values of one temporal component, concatenated over chunks in sample order."""
    parts = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            parts.append((batch.column("sample").to_numpy(), batch.column(component)))
    parts.sort(key=lambda p: int(p[0][0]))
    return pa.concat_arrays([p[1] for p in parts])


@pytest.fixture(scope="module")
def saved(trial: tuple[Path, Script], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Script]:
    path, script = trial
    out = tmp_path_factory.mktemp("rrd") / "slide.rrd"
    viewed = save_trial(path, out)
    assert viewed.output == out
    return out, script


def test_rrd_holds_one_recording_and_its_blueprint(saved: tuple[Path, Script]) -> None:
    reader = RrdReader(saved[0])
    [recording] = reader.recordings()
    assert recording.application_id == APPLICATION_ID
    assert [b.application_id for b in reader.blueprints()] == [APPLICATION_ID]


def test_every_sample_stream_has_one_row_per_sample(saved: tuple[Path, Script]) -> None:
    rows = rows_by_entity(saved[0])
    n = saved[1].samples
    assert {e: rows.get(e) for e in PER_SAMPLE} == dict.fromkeys(PER_SAMPLE, n)
    assert rows[ent.FORCE_TARGET] == rows[ent.FORCE_CONTROLLER] == n
    assert ent.PRESSURE_COUNTS not in rows  # only with raw_counts


def test_state_lanes_hold_changes_only(saved: tuple[Path, Script]) -> None:
    rows = rows_by_entity(saved[0])
    assert rows[ent.PHASE_STATE] == len(SCRIPT)  # each scripted phase differs from the one before
    states = _column(saved[0], ent.SLIP_STATE, "StateChange:state").flatten().to_pylist()
    # no contact, static, slip, static, slip, static, slip (rotation), no contact
    assert states[:3] == ["no-contact", "static", "slip-translation"]
    assert states[-2:] == ["slip-rotation", "no-contact"]
    assert all(a != b for a, b in itertools.pairwise(states))


def test_static_parts_are_logged(saved: tuple[Path, Script]) -> None:
    assert {ent.TRIAL_DOCUMENT, ent.SURFACE, ent.TCP_PATH, ent.WORLD} <= static_entities(saved[0])


def test_slip_series_matches_the_script(saved: tuple[Path, Script]) -> None:
    script = saved[1]
    slip = _column(saved[0], ent.SLIP_SERIES, "Scalars:scalars").flatten().to_numpy(zero_copy_only=False)
    expected = np.where(script.contact, script.slip.astype(float), np.nan)
    np.testing.assert_array_equal(slip, expected)


def test_taxel_images_are_in_the_physical_layout(
    trial: tuple[Path, Script], saved: tuple[Path, Script]
) -> None:
    tensors = _column(saved[0], ent.TAXELS, "Tensor:data").flatten()
    shapes = tensors.field("shape").flatten().to_numpy().reshape(-1, 2)
    assert (shapes == [2, 3]).all()
    buffers = tensors.field("buffer")
    f32 = buffers.field([buffers.type.field(i).name for i in range(buffers.type.num_fields)].index("F32"))
    images = f32.flatten().to_numpy().reshape(-1, 2, 3)
    with TrialReader(trial[0]) as reader:
        frame = reader.frame(SYNC_SAMPLE)
    kpa = frame.select(f"pressure_zeroed_kpa_{i}" for i in range(6)).to_numpy()
    np.testing.assert_allclose(images, to_image(kpa).astype(np.float32))
    assert images[500, 0].tolist() == pytest.approx(kpa[500, [5, 4, 3]].astype(np.float32).tolist())


def test_timelines_are_host_time_and_sample_index(
    trial: tuple[Path, Script], saved: tuple[Path, Script]
) -> None:
    with TrialReader(trial[0]) as reader:
        log_time = reader.frame(SYNC_SAMPLE).get_column("log_time_ns").to_numpy()
    for chunk in RrdReader(saved[0]).stream():
        if chunk.entity_path == ent.PRESSURE_KPA and not chunk.is_static:
            assert set(chunk.timeline_names) == {ent.HOST_TIME, ent.SAMPLE}
            batch = chunk.to_record_batch()
            sample = batch.column(ent.SAMPLE).to_numpy()
            host = batch.column(ent.HOST_TIME).cast(pa.int64()).to_numpy()
            np.testing.assert_array_equal(host, log_time[sample])


def test_raw_counts_add_the_counts_series(trial: tuple[Path, Script], tmp_path: Path) -> None:
    out = tmp_path / "counts.rrd"
    save_trial(trial[0], out, LogOptions(raw_counts=True))
    assert rows_by_entity(out)[ent.PRESSURE_COUNTS] == trial[1].samples


def test_trial_without_maneuver_state(bare_trial: tuple[Path, Script], tmp_path: Path) -> None:
    out = tmp_path / "bare.rrd"
    viewed = save_trial(bare_trial[0], out)
    rows = rows_by_entity(out)
    assert ent.PHASE_STATE not in rows and ent.FORCE_TARGET not in rows
    assert rows[ent.PRESSURE_KPA] == bare_trial[1].samples
    assert viewed.summary is not None
    assert viewed.summary.surface.kind == "cylinder"
    assert viewed.summary.surface.top_m == (0.5, -0.1, 0.25)
    assert viewed.summary.surface.source == "metadata"


def test_raw_load_keeps_the_mcap_topics(trial: tuple[Path, Script], tmp_path: Path) -> None:
    out = tmp_path / "raw.rrd"
    viewed = save_trial(trial[0], out, LogOptions(raw=True))
    assert viewed.summary is None
    rows = rows_by_entity(out)
    assert rows["/sync/sample"] == rows["/maneuver/state"] == trial[1].samples
    [recording] = RrdReader(out).recordings()
    assert recording.application_id == "slipkit_trial"


def test_summary_counts_slip_samples(
    saved: tuple[Path, Script], trial: tuple[Path, Script], tmp_path: Path
) -> None:
    viewed = save_trial(trial[0], tmp_path / "again.rrd")
    assert viewed.summary is not None
    assert viewed.summary.slip_samples == int((trial[1].slip & trial[1].contact).sum())
    assert viewed.summary.pressure_source == "kpa"
    assert not list(tmp_path.glob("*.partial"))
