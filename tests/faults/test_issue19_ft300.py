"""Issue 19: the FT300 wrist sensor on the simulated rig, through both of its connections, under
the faults the other devices face; and the arm that regulates on it stops when it goes silent.

Each recording runs on the rig's own emulated FT300 (URCap on HOST:63351, or the serial adapter's
pty behind the rig's symlink); the faults come through the rig's fault channel. What is checked is
the trial file: the recording completes, the loss is in `/diagnostics`, the gap is in `/ft/wrench`
and `/sync/sample`'s wrench is NaN where the sensor said nothing (never a stale value).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import pytest

from maneuvers.arm import UrArm
from maneuvers.executor import CycleRecord, ManeuverExecutor, Outcome
from maneuvers.paths import Phase
from maneuvers.sensor_arm import SensorArm
from recorder.ft_mount import FtMount
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.trialreplay import replay_trial
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from sim.launcher import SimRig
from slipkit.devices import open_ft300, open_robot, open_takktile, sim_ft300_mount, sim_ft300_url
from tests.conftest import SimRigPool
from tests.maneuvers.rigtools import CONFIG, START, strokes
from tests.wait import wait_until

pytestmark = pytest.mark.slow

MS = 1_000_000


def _record(
    rig: SimRig, out: Path, name: str, url: str, *, fault: str, wait_s: float = 1.2
) -> RecordingResult:
    mount = sim_ft300_mount()
    config = RecorderConfig(
        out_dir=out,
        trial=TrialInfo(trial_id=name),
        rig=RigConfig(robot_url=rig.robot_url, force_source="ft300", force_url=url, force_mount=mount),
    )
    session = RecordingSession(
        config,
        takktile=lambda: open_takktile(rig.takktile_url),
        robot=lambda: open_robot(rig.robot_url),
        wrench=lambda: open_ft300(url, mount),
    )
    session.start()

    def ft300_received() -> int:
        status = session.status()
        assert status.state in ("starting", "recording"), status.state
        stats = status.streams.get("ft300")
        return 0 if stats is None or status.state != "recording" else stats.received

    wait_until(lambda: ft300_received() >= 50, what="half a second of FT300 frames recorded")
    for command in fault.split(";"):
        rig.faults.command(command.strip())
        time.sleep(0.15)  # the faults' sequence, as the behaviour under test
    # the stream carried on after them: half a second more, and at least `wait_s` in all
    after_faults, until = ft300_received(), time.monotonic() + wait_s
    wait_until(
        lambda: ft300_received() >= after_faults + 50 and time.monotonic() >= until,
        what="FT300 frames after the faults",
    )
    return session.stop()


def _events(path: Path) -> list[str]:
    with TrialReader(path) as reader:
        return [
            dict((kv.key, kv.value) for kv in s.values).get("event", "")
            for _, d in reader.messages(topics.DIAGNOSTICS)
            for s in d.status
            if s.name == "slipkit/recorder/ft300"
        ]


def _frames(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with TrialReader(path) as reader:
        ft = reader.frame(topics.FT_WRENCH)
        sync = reader.frame(topics.SYNC_SAMPLE)
    force = sync["tcp_force_2"].to_numpy()  # Fz, base frame
    return ft["receive_ns"].to_numpy(), sync["stamp_ns"].to_numpy(), force


def _urcap(rig: SimRig) -> str:
    return sim_ft300_url(rig.ft300_urcap_address)


def test_a_urcap_drop_is_a_loss_and_a_reconnect(sim_rig_pool: SimRigPool, tmp_path: Path) -> None:
    """The URCap closing the connection (it keeps listening): lost, reconnected at once, a frame
    or two missing at most."""
    rig = sim_rig_pool.get(surface="planar")
    result = _record(rig, tmp_path, "drop", _urcap(rig), fault="ft300 drop")
    assert result.complete
    events = _events(result.path)
    assert "lost" in events and "reconnected" in events
    assert result.timing.reconnects["ft300"] == 1 and result.timing.gaps["ft300"] >= 1
    receive, _, force = _frames(result.path)
    assert np.diff(receive).max() < 60 * MS
    assert np.isfinite(force).all()
    # A replay feeds the recorded /ft/wrench (not the controller's force): the same wrench, lost
    # frames included, but for the robot samples ahead of the first recorded reading (the readings
    # of the tare before the trial are not recorded).
    (tmp_path / "replayed").mkdir()
    again = replay_trial(result.path, tmp_path / "replayed", trial_id="again")
    replayed = _frames(again.path)[2]
    known = np.isfinite(replayed)
    assert known[10:].all() and np.array_equal(replayed[known], force[known])


def test_a_urcap_stall_is_a_gap_with_nan_wrench(sim_rig_pool: SimRigPool, tmp_path: Path) -> None:
    rig = sim_rig_pool.get(surface="planar")
    result = _record(rig, tmp_path, "stall", _urcap(rig), fault="ft300 stall 0.8")
    assert result.complete
    assert "lost" in _events(result.path)  # silent past silence_ms (500 ms)
    assert result.timing.gaps["ft300"] >= 1
    receive, stamps, force = _frames(result.path)
    gap = int(np.argmax(np.diff(receive)))
    assert receive[gap + 1] - receive[gap] > 700 * MS  # the gap is in /ft/wrench ...
    inside = (stamps > receive[gap] + 40 * MS) & (stamps < receive[gap + 1] - 10 * MS)
    assert inside.any() and np.isnan(force[inside]).all()  # ... and NaN in /sync/sample
    outside = (stamps < receive[gap] - 20 * MS) | (stamps > receive[gap + 1] + 20 * MS)
    assert np.isfinite(force[outside]).all()


def test_serial_faults_each_a_diagnostic_never_a_crash(
    sim_rig_pool: SimRigPool, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Garbage on the line and a bad CRC frame cost at most a frame each; unplugging the adapter
    is a loss and a reconnect; the adapter at its default 16 ms latency timer is named with the fix."""
    rig = sim_rig_pool.get(surface="planar")
    url = f"ft300+serial://{rig.ft300_serial_port}"
    with caplog.at_level(logging.WARNING):
        result = _record(
            rig,
            tmp_path,
            "serial",
            url,
            fault="ft300 garbage; ft300 crc; ft300 unplug; ft300 replug",
            wait_s=2.0,
        )
    assert result.complete
    events = _events(result.path)
    assert "lost" in events and "reconnected" in events
    assert result.timing.reconnects["ft300"] >= 1
    assert any("latency_timer" in r.getMessage() or "latency timer" in r.getMessage() for r in caplog.records)
    receive, _, force = _frames(result.path)
    assert np.diff(receive).max() > 50 * MS
    assert np.isfinite(force).mean() > 0.6  # most of the trial has a wrench


def test_a_silent_sensor_stops_the_arm_mid_slide(sim_rig_pool: SimRigPool) -> None:
    """Regulating on a stale force would press blind: the maneuver ends (connection_lost), the
    arm is stopped, and the message names the sensor."""
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()
    arm = UrArm(rig.robot_host)
    arm.connect()
    records: list[CycleRecord] = []

    def stall_once_sliding(r: CycleRecord) -> None:
        records.append(r)
        if r.phase is Phase.SLIDE and sum(x.phase is Phase.SLIDE for x in records) == 20:
            rig.faults.ft300_stall(1.5)

    try:
        with open_ft300(_urcap(rig), sim_ft300_mount()) as sensor:
            executor = ManeuverExecutor(SensorArm(arm, sensor), CONFIG, on_cycle=stall_once_sliding)
            result = executor.run(strokes(0.05), 5.0, start_pose=START)
        assert result.outcome is Outcome.CONNECTION_LOST, result.message
        assert "ft300" in result.message and "force sensor" in result.message
        time.sleep(0.3)
        speed = arm.read().tcp_speed
        assert math.hypot(*speed[:3]) < 1e-3  # at rest
    finally:
        arm.close()
        rig.faults.reset()


def test_the_tare_removes_bias_and_weight_and_the_regulated_force_is_true(sim_rig_pool: SimRigPool) -> None:
    """Against the world: after the tare the sensor reads ~0 in the air, and the force it holds
    while sliding is the world's true normal force within 0.3 N RMS."""
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()
    arm = UrArm(rig.robot_host)
    arm.connect()
    records: list[CycleRecord] = []
    try:
        with rig.feed() as feed, open_ft300(_urcap(rig), sim_ft300_mount()) as sensor:
            untared = sensor.wrench(arm.read().tcp_pose)
            executor = ManeuverExecutor(SensorArm(arm, sensor), CONFIG, on_cycle=records.append)
            since = time.monotonic_ns()
            result = executor.run(strokes(0.05), 5.0, start_pose=START)
            history = feed.history(since)
            tare = sensor.tare_value
    finally:
        arm.close()
    assert result.outcome is Outcome.COMPLETED, result.message
    assert tare is not None and tare.readings >= 10
    assert max(abs(v) for v in tare.bias[:3]) > 0.05  # the emulated sensor has a bias to remove
    assert abs(untared[2]) > 0.05  # ... that shows before the tare
    stamps = np.array([h.stamp_ns for h in history])
    normal = np.array([h.normal_force_n for h in history])
    slide = [r for r in records if r.phase is Phase.SLIDE]
    truth = normal[np.clip(np.searchsorted(stamps, [r.stamp_ns for r in slide]), 0, len(stamps) - 1)]
    assert float(np.sqrt(np.mean((truth - 5.0) ** 2))) < 0.3
    in_air = [r for r in records if r.phase is Phase.APPROACH and r.stamp_ns > tare.stamp_ns]
    assert in_air and max(abs(r.measured_force_n) for r in in_air[:20]) < 0.5


def test_a_rig_file_chooses_the_ft300(tmp_path: Path) -> None:
    from recorder.rigfile import load_rig

    rig_toml = tmp_path / "rig.toml"
    rig_toml.write_text(
        '[force]\nsource = "ft300"\nurl = "ft300+urcap://192.168.1.10"\ntip_m = [0, 0, 0.08]\n'
        "tool_mass_kg = 0.25\n"
    )
    rig = load_rig(rig_toml)
    assert rig.force_source == "ft300" and rig.force_url == "ft300+urcap://192.168.1.10"
    assert rig.force_mount == FtMount(tip_m=(0.0, 0.0, 0.08), tool_mass_kg=0.25)
    rig_toml.write_text('[force]\nsource = "ft300"\n')
    with pytest.raises(ValueError, match="ft300 needs its URL"):
        load_rig(rig_toml)
    rig_toml.write_text('[force]\nsource = "ft300"\nurl = "ft300+urcap://h"\ntip = [0, 0, 0.08]\n')
    with pytest.raises(ValueError, match=r"force\.tip: unknown key; did you mean 'tip_m'"):
        load_rig(rig_toml)


def test_regulating_on_the_cb3_estimate_does_not_hold_a_few_newtons(sim_rig_pool: SimRigPool) -> None:
    """What the plan's dry run refuses, done anyway: the emulated CB3's joint-current estimate
    (UR: ±10 N) cannot hold 5 N; the maneuver trips the force limit on noise or misses the force
    by more than a newton against the world's truth."""
    rig = sim_rig_pool.get(surface="planar", controller="cb3")
    rig.faults.reset()
    arm = UrArm(rig.robot_host)
    arm.connect()
    records: list[CycleRecord] = []
    try:
        with rig.feed() as feed:
            since = time.monotonic_ns()
            result = ManeuverExecutor(arm, CONFIG, on_cycle=records.append).run(
                strokes(0.05), 5.0, start_pose=START
            )
            history = feed.history(since)
    finally:
        arm.close()
        rig.faults.reset()
    if result.outcome is not Outcome.COMPLETED:
        assert result.outcome in (Outcome.FORCE_LIMIT, Outcome.NO_CONTACT), result.message
        return
    stamps = np.array([h.stamp_ns for h in history])
    normal = np.array([h.normal_force_n for h in history])
    slide = [r.stamp_ns for r in records if r.phase is Phase.SLIDE]
    truth = normal[np.clip(np.searchsorted(stamps, slide), 0, len(stamps) - 1)]
    assert float(np.sqrt(np.mean((truth - 5.0) ** 2))) > 1.0
