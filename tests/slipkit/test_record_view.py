"""`slipkit record --view`: the session's samples reach a live Rerun view from the view's own thread
(saved to an .rrd here instead of a viewer window), and the trial keeps every sample."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingSession
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from slipkit.devices import open_robot, open_takktile
from slipkit.replayview import ReplayView, SessionView
from tests.conftest import SimRigPool
from tests.wait import wait_until
from viewer.live import LiveViewConfig


@pytest.mark.slow
def test_a_recording_is_shown_live_and_loses_nothing(sim_rig_pool: SimRigPool, tmp_path: Path) -> None:
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    rig.faults.reset()
    info = TrialInfo(trial_id="shown")
    session = RecordingSession(
        RecorderConfig(out_dir=tmp_path, trial=info, rig=RigConfig(robot_url=rig.robot_url)),
        takktile=lambda: open_takktile(rig.takktile_url),
        robot=lambda: open_robot(rig.robot_url),
    )
    rrd = tmp_path / "live.rrd"
    shown = SessionView(session, ReplayView(LiveViewConfig(trial=info, sink="save", save_path=rrd)))
    try:
        session.start()
        wait_until(lambda: session.status().synced >= 100, timeout=20, what="a second of samples")
        time.sleep(0.2)  # a little more recording, not a wait for a condition
    finally:
        result = session.stop()
        shown.close()
    with TrialReader(result.path) as reader:
        synced = len(reader.frame(topics.SYNC_SAMPLE))
    # what the session handed over, less what a full subscription dropped, was sent to the view
    assert shown.view.view.sent + shown.view.given_up + session.subscriber_drops == synced
    assert shown.view.view.sent > 0.9 * synced
    assert len(RrdReader(rrd).recordings()) == 1
