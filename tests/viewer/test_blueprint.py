"""The layouts: the shipped raw-trial .rbl, the trial blueprint with and without counts."""

from __future__ import annotations

from pathlib import Path

import rerun as rr
from rerun.chunk import RrdReader

from viewer import RAW_APPLICATION_ID, SHIPPED_BLUEPRINT, save_raw_blueprint, trial_blueprint


def test_shipped_blueprint_is_a_raw_trial_blueprint() -> None:
    assert SHIPPED_BLUEPRINT.name == "slipkit_trial.rbl"
    [store] = RrdReader(SHIPPED_BLUEPRINT).blueprints()
    assert store.application_id == RAW_APPLICATION_ID
    assert not RrdReader(SHIPPED_BLUEPRINT).recordings()


def test_saved_blueprint_names_its_application(tmp_path: Path) -> None:
    path = save_raw_blueprint(tmp_path / "x.rbl", "my_trial")
    assert [b.application_id for b in RrdReader(path).blueprints()] == ["my_trial"]


def _view_names(blueprint: object, tmp_path: Path) -> set[str]:
    path = tmp_path / "bp.rbl"
    blueprint.save("probe", path)  # type: ignore[attr-defined]
    names: set[str] = set()
    for chunk in RrdReader(path).stream(store=RrdReader(path).blueprints()[0]):
        batch = chunk.to_record_batch()
        for column in batch.schema.names:
            if column.endswith(":display_name"):
                names.update(str(v) for v in batch.column(column).flatten().to_pylist())
    return names


def test_trial_blueprint_views(tmp_path: Path) -> None:
    names = _view_names(trial_blueprint(look_at_m=(0.4, -0.3, 0.2)), tmp_path)
    assert {"Pressure, zeroed [kPa]", "Taxels (top 5 4 3, bottom 0 1 2)", "Slip label", "Normal force [N]",
            "Slip state / maneuver phase", "TCP path over the surface", "Trial"} <= names  # fmt: skip
    assert "Pressure, zeroed [ADC counts]" not in names
    assert "Pressure, zeroed [ADC counts]" in _view_names(trial_blueprint(raw_counts=True), tmp_path)


def test_blueprint_attaches_to_a_recording(tmp_path: Path) -> None:
    rec = rr.RecordingStream("slipkit")
    rec.save(tmp_path / "empty.rrd", default_blueprint=trial_blueprint(live=True))
    rec.flush()
    rec.disconnect()
    assert RrdReader(tmp_path / "empty.rrd").blueprints()
