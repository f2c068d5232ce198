"""replay_trial: a trial without raw streams or calibration is refused with a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest

from recorder.errors import RecorderConfigError
from recorder.trialreplay import replay_trial
from schemas.metadata import TrialInfo
from schemas.trial import TrialWriter


def test_a_trial_without_calibration_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bare.mcap"
    with TrialWriter(path, trial=TrialInfo(trial_id="bare")):
        pass
    with pytest.raises(RecorderConfigError, match="only recorded trials replay"):
        replay_trial(path, tmp_path, trial_id="again")
