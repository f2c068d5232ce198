"""Labels of synthetic trials with known motion, read back through the TrialReader."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

from labeller.errors import UnusableTrialError
from labeller.samples import SAMPLE_COLUMNS, LabelledTrial, label_trial
from labeller.sources import discover, load_trial
from labeller.summary import has_strokes, slip_segments, stroke_table, summarize
from sim.synthetic_phases import TrialSpec, slide, static, write_trial


def _labelled(path: Path) -> LabelledTrial:
    loaded = load_trial(path)
    return label_trial(loaded.samples, trial=loaded.trial, rig=loaded.rig, maneuver=loaded.maneuver)


def test_known_motion_gets_known_labels(trial_dir: Path) -> None:
    # trial_0: static 250, slide +x 300 @ 5 cm/s, static 200, rotate -1 rad/s 250, static 150
    frame = _labelled(trial_dir / "trial_0.mcap").frame
    assert frame.columns == list(SAMPLE_COLUMNS)
    kinds = frame["slip_type"].cast(pl.String).to_list()
    assert kinds[:250] == ["none"] * 250
    assert kinds[250:550] == ["translation"] * 300
    assert kinds[750:1000] == ["rotation"] * 250
    assert frame["direction_class"][250:550].unique().to_list() == [5]  # +x
    assert frame["direction_kind"][250].__str__() == "primary"
    assert frame["sensor_vx_mps"][300] == pytest.approx(0.05)
    assert frame["sensor_wz_radps"][800] == pytest.approx(-1.0)
    assert frame["curvature"].unique().to_list() == ["planar"]


def test_oblique_direction(trial_dir: Path) -> None:
    frame = _labelled(trial_dir / "trial_1.mcap").frame  # slide towards 45 deg on the sphere
    assert frame["direction_class"][300] == 6
    assert str(frame["direction_kind"][300]) == "oblique"
    assert frame["curvature"][0] == "sphere"


def test_invalid_rows_are_excluded(trial_dir: Path) -> None:
    labelled = _labelled(trial_dir / "trial_3.mcap")
    frame = labelled.frame
    assert frame["status"][900:910].cast(pl.String).unique().to_list() == ["robot_invalid"]
    assert not set(range(900, 910)) & set(labelled.window_ends.tolist())


def test_summary_per_stroke(trial_dir: Path) -> None:
    labelled = _labelled(trial_dir / "trial_0.mcap")
    summary = summarize(labelled.frame, len(labelled.window_ends))
    assert (summary.samples, summary.labelled, summary.slip) == (1150, 1150, 550)
    assert summary.slip_types == {"none": 600, "translation": 300, "rotation": 250, "both": 0}
    assert summary.slip_fraction == pytest.approx(550 / 1150)
    assert has_strokes(labelled.frame)
    strokes = stroke_table(labelled.frame)
    assert strokes["stroke_index"].to_list() == [0, 1]
    assert strokes["slip"].to_list() == [300, 250]


def test_summary_per_slip_segment(trial_dir: Path) -> None:
    labelled = _labelled(trial_dir / "trial_1.mcap")  # gap after row 400, no maneuver stream
    assert not has_strokes(labelled.frame)
    segments = slip_segments(labelled.frame)
    assert segments.select("start_row", "end_row").rows() == [(250, 400), (401, 549), (750, 999)]
    assert segments["slip_type"].cast(pl.String).to_list() == ["translation", "translation", "rotation"]


def test_discover_finds_trials_recursively_and_sorted(trial_dir: Path, tmp_path: Path) -> None:
    nested = tmp_path / "a" / "b"
    nested.mkdir(parents=True)
    write_trial(nested, TrialSpec(trial_id="deep", phases=[static(10)]))
    (tmp_path / "notes.txt").write_text("not a trial")
    found = discover([tmp_path, trial_dir / "trial_2.mcap", trial_dir / "trial_2.mcap"])
    assert sorted(p.name for p in found) == ["deep.mcap", "trial_2.mcap"]
    assert found == sorted(found, key=lambda p: str(p.resolve()))


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("unfinished.mcap.partial", "unfinished recording"),
        ("corrupt.mcap", "cannot be read"),
        ("nosync.mcap", "no /sync/sample stream"),
        ("missing.mcap", "cannot be read"),
    ],
)
def test_unusable_trials_say_why(trial_dir: Path, name: str, match: str) -> None:
    with pytest.raises(UnusableTrialError, match=match):
        load_trial(trial_dir / name)


def test_lever_arm_from_rig_metadata(tmp_path: Path) -> None:
    spec = TrialSpec(
        trial_id="lever",
        phases=[slide(50, 0.01, 90.0)],
        sensor_to_tcp=(0.0, 0.0, 0.0, 0.0, 0.0, 1.5707963267948966),
    )
    frame = _labelled(write_trial(tmp_path, spec)).frame
    # TCP +y motion, seen by a sensor frame turned +90 deg about the TCP z axis, is sensor +x.
    assert frame["sensor_vx_mps"][10] == pytest.approx(0.01, abs=1e-12)
    assert frame["sensor_vy_mps"][10] == pytest.approx(0.0, abs=1e-12)
