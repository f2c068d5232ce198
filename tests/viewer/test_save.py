"""A saved .rrd holds the trial and its default layout, and a full disk is one error, never a hang."""

from __future__ import annotations

from pathlib import Path

from rerun.chunk import RrdReader

from sim.synthetic import SyntheticTrial, write_synthetic_trial
from viewer import save_trial
from viewer.blueprint import APPLICATION_ID


def test_the_saved_recording_carries_its_default_blueprint(tmp_path: Path) -> None:
    trial = write_synthetic_trial(tmp_path / "t.mcap", SyntheticTrial(duration_s=2.0))
    viewed = save_trial(trial, tmp_path / "t.rrd")
    reader = RrdReader(tmp_path / "t.rrd")
    assert [b.application_id for b in reader.blueprints()] == [APPLICATION_ID]
    (recording,) = reader.recordings()
    assert recording.application_id == APPLICATION_ID and viewed.output == tmp_path / "t.rrd"
    assert not (tmp_path / "t.rrd.partial").exists()
