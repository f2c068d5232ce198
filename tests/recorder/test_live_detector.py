"""A live detector beside a recording on the simulated rig: its answers on /detector/output, each
the detector's answer for the window of /sync/samples it names, its identity in the trial's
metadata; a detector that is killed, raises or hangs costs the recording no sample."""

from __future__ import annotations

import io
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from rich.console import Console

from detectors.live import LiveConfig, LiveDetector
from detectors.rule import ConsecutiveRule
from recorder.clock import VirtualClock
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.sidecar import DIAGNOSTIC_NAME
from recorder.trialreplay import recorded_sources
from schemas import topics
from schemas.metadata import DetectorInfo, TrialInfo
from schemas.trial import TrialReader
from sim.launcher import SimRig
from slipkit.devices import open_robot, open_takktile
from slipkit.recordview import render_status
from tests.conftest import SimRigPool
from tests.detectors import plugins
from tests.viewer.conftest import rows_by_entity
from tests.viewer.test_detector_lane import view_names
from tests.wait import wait_until
from viewer import entities as ent
from viewer import save_trial
from viewer.blueprint import DETECTOR_VIEW

pytestmark = pytest.mark.slow
TRIAL_S = 2.0


@dataclass
class Trial:
    result: RecordingResult
    sync: pl.DataFrame
    raw: pl.DataFrame
    output: pl.DataFrame | None
    detector: DetectorInfo | None
    entries: list[tuple[int, str, dict[str, str]]]  # the detector's /diagnostics: level, message, values
    live: LiveDetector
    panel: str = ""  # the live panel near the trial's end


def record(rig: SimRig, out: Path, live: LiveDetector, *, during: object = None) -> Trial:
    """A TRIAL_S recording with `live` beside it; `during(session)` runs once it records."""
    config = RecorderConfig(
        out_dir=out, trial=TrialInfo(trial_id="live"), rig=RigConfig(robot_url=rig.robot_url), detector=live
    )
    session = RecordingSession(
        config, takktile=lambda: open_takktile(rig.takktile_url), robot=lambda: open_robot(rig.robot_url)
    )
    session.start()
    try:
        wait_until(lambda: session.status().synced >= 30, what="the first samples")
        if callable(during):
            during(session)
        end = time.monotonic() + TRIAL_S
        wait_until(lambda: time.monotonic() >= end or session.failed, what="the trial's end", poll_s=0.05)
        panel = io.StringIO()
        Console(file=panel, width=120).print(render_status(session.status(), trial="live"))
    finally:
        result = session.stop(timeout_s=10.0)  # a hung detector must not hold the stop up
    with TrialReader(result.path) as reader:
        output = reader.frame(topics.DETECTOR_OUTPUT) if topics.DETECTOR_OUTPUT in reader.channels else None
        entries = [
            (s.level, s.message, {kv.key: kv.value for kv in s.values})
            for _, m in reader.messages(topics.DIAGNOSTICS)
            for s in m.status
            if s.name == DIAGNOSTIC_NAME
        ]
        return Trial(result, reader.frame(topics.SYNC_SAMPLE), reader.frame(topics.TAKKTILE_RAW), output,
                     reader.detector, entries, live, panel.getvalue())  # fmt: skip


def assert_every_sample(trial: Trial) -> None:
    """Every frame read is a /sync/sample, as without a detector: it cost nothing. (Frames the
    board sent while a loaded machine starved the reader are missed before the host, detector or
    not: `timing.missed`, not asserted here.)"""
    assert trial.result.complete
    n = len(trial.raw)
    assert n >= 100 * TRIAL_S * 0.9
    assert trial.sync["takktile_seq"].to_list() == trial.raw["seq"].to_list() == list(range(n))
    assert trial.sync["seq"].to_list() == list(range(n))
    assert trial.result.messages[topics.SYNC_SAMPLE] == trial.result.timing.samples == n


@pytest.fixture(scope="module")
def working(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Trial:
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    rig.faults.reset()
    with LiveDetector(plugins.TrendDetector()) as live:
        return record(rig, tmp_path_factory.mktemp("working"), live)


def test_each_answer_is_the_detectors_answer_for_the_window_it_names(working: Trial) -> None:
    assert_every_sample(working)
    out = working.output
    assert out is not None
    sync = working.sync.sort("seq")
    seqs = out["sync_seq"].to_numpy().astype(np.int64)
    assert (np.diff(seqs) > 0).all() and seqs[0] >= plugins.WINDOW - 1
    # the header stamp is that /sync/sample's header stamp
    np.testing.assert_array_equal(out["header_stamp_ns"].to_numpy(), sync["header_stamp_ns"].to_numpy()[seqs])
    # and the probability is the detector's for the window ending there, recomputed from the trial
    counts = np.stack([sync[f"pressure_zeroed_counts_{i}"].to_numpy() for i in range(6)], axis=1)
    windows = np.stack([counts[s - plugins.WINDOW + 1 : s + 1] for s in seqs]).astype(np.float32)
    probability = out["probability"].to_numpy()
    np.testing.assert_allclose(probability, plugins.trend_probability(windows), rtol=1e-6)
    np.testing.assert_array_equal(out["slip"].to_numpy(), ConsecutiveRule().apply(probability))
    # written at or after the sample it answers (log time: the newest sample offered then)
    assert (out["log_time_ns"].to_numpy() >= sync["log_time_ns"].to_numpy()[seqs]).all()


def test_answers_come_at_the_sample_rate_and_the_rest_are_counted(working: Trial) -> None:
    out = working.output
    assert out is not None
    windows = len(working.sync) - (plugins.WINDOW - 1)
    (level, _, values), *_ = [e for e in working.entries if e[2].get("event") == "summary"]
    assert int(values["offered"]) == windows
    assert int(values["answered"]) == len(out)
    assert int(values["dropped"]) + int(values["unanswered"]) + int(values["invalid"]) == windows - len(out)
    assert len(out) >= 0.9 * windows  # a detector this fast keeps up, even on a loaded machine
    assert level in (0, 1)


def test_the_detector_is_named_in_the_trial_metadata(working: Trial) -> None:
    info = working.detector
    assert info is not None
    assert info == working.live.record()
    assert info.name == "tests.detectors.plugins:TrendDetector" and info.model_sha256 == "0" * 64
    assert info.window == plugins.WINDOW and info.runner == "child process"
    assert "2 consecutive outputs" in info.rule


def test_the_live_panel_shows_the_detectors_answer(working: Trial) -> None:
    assert "detector: " in working.panel and "answered" in working.panel


def test_killing_the_detector_costs_the_recording_no_sample(sim_rig: SimRig, tmp_path: Path) -> None:
    with LiveDetector(plugins.TrendDetector()) as live:
        pid = live.pid
        assert pid is not None

        def kill(session: RecordingSession) -> None:
            wait_until(lambda: session.status().synced >= 60, what="answers before the kill")
            os.kill(pid, signal.SIGKILL)

        trial = record(sim_rig, tmp_path, live, during=kill)
    assert_every_sample(trial)
    assert trial.output is not None and len(trial.output) > 0  # it answered before it died
    died = [m for level, m, _ in trial.entries if level == 2]
    assert died and "killed by SIGKILL" in died[0]
    last_answer = int(trial.output["sync_seq"].max())
    assert last_answer < len(trial.sync) - 50  # it answered nothing after its death


def test_a_detector_that_raises_costs_the_recording_no_sample(sim_rig: SimRig, tmp_path: Path) -> None:
    with LiveDetector(plugins.RaisingDetector()) as live:
        trial = record(sim_rig, tmp_path, live)
    assert_every_sample(trial)
    died = [m for level, m, _ in trial.entries if level == 2]
    assert died and "RuntimeError: the model fell over" in died[0]
    assert "detector stopped: predict raised RuntimeError" in trial.panel


def test_a_hanging_detector_costs_no_sample_and_the_recording_stops_on_time(
    sim_rig: SimRig, tmp_path: Path
) -> None:
    live = LiveDetector(plugins.HangingDetector(), LiveConfig(stall_s=0.5, close_timeout_s=0.5)).start()
    try:
        trial = record(sim_rig, tmp_path, live)
    finally:
        live.close()
    assert_every_sample(trial)
    died = [m for level, m, _ in trial.entries if level == 2]
    assert died and "no answer for 0.5 s" in died[0]
    assert trial.result.timing.duration_s < TRIAL_S + 3.0


def test_the_recorded_trial_opens_in_the_viewer_with_the_detector_lane(
    working: Trial, tmp_path: Path
) -> None:
    out = tmp_path / "live.rrd"
    viewed = save_trial(working.result.path, out)
    assert working.output is not None and viewed.summary is not None
    assert viewed.summary.rows[ent.DETECTOR_PROBABILITY] == len(working.output)
    assert rows_by_entity(out)[ent.DETECTOR_SLIP] == len(working.output)
    assert DETECTOR_VIEW in view_names(out)


def test_a_replay_takes_the_same_detector_and_accounts_for_every_window(
    working: Trial, tmp_path: Path
) -> None:
    """The seam a replay uses: the same LiveDetector in RecorderConfig, a session on a virtual clock
    as fast as possible; the child cannot keep up, so windows are dropped, and every one is counted."""
    takktile, robot = recorded_sources(working.result.path)
    with LiveDetector(plugins.TrendDetector(), LiveConfig(max_batch=8)) as live:
        config = RecorderConfig(out_dir=tmp_path, trial=TrialInfo(trial_id="again"), detector=live)
        result = RecordingSession(config, takktile=takktile, robot=robot, clock=VirtualClock()).replay()
        counts = live.counters()
    with TrialReader(result.path) as reader:
        sync = reader.frame(topics.SYNC_SAMPLE).sort("seq")
        out = reader.frame(topics.DETECTOR_OUTPUT)
    windows = len(sync) - (plugins.WINDOW - 1)
    assert counts["offered"] == windows == len(working.sync) - (plugins.WINDOW - 1)
    assert counts["answered"] == len(out) > 0
    assert counts["answered"] + counts["dropped"] + counts["unanswered"] + counts["invalid"] == windows
    seqs = out["sync_seq"].to_numpy().astype(np.int64)
    c = np.stack([sync[f"pressure_zeroed_counts_{i}"].to_numpy() for i in range(6)], axis=1)
    expected = plugins.trend_probability(
        np.stack([c[s - plugins.WINDOW + 1 : s + 1] for s in seqs]).astype(np.float32)
    )
    np.testing.assert_allclose(out["probability"].to_numpy(), expected, rtol=1e-6)
