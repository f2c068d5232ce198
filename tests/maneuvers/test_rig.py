"""The executor on the simulated rig through the real ur-rtde client: force, path, safety."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from maneuvers.executor import CycleRecord, ExecutorConfig, ManeuverExecutor, Outcome
from maneuvers.force import ForceConfig, PidConfig
from maneuvers.paths import AsteriskSpec, Phase, StaticSpec, asterisk, static_hold
from tests.conftest import SimRigPool
from tests.maneuvers.rigtools import (
    CONFIG,
    SAFETY,
    SHORT,
    START,
    StopDuringStroke,
    cruise,
    moving_average,
    run,
    run_on_time,
    sensor_velocity,
    slide_forces,
    ur_arm,
)

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("surface", "speed_mps", "force_n"),
    [("planar", 0.10, 7.5), ("sphere", 0.075, 5.0), ("cylinder-x", 0.075, 2.5), ("cylinder-y", 0.10, 5.0)],
)
def test_force_and_path_follow_the_plan(
    sim_rig_pool: SimRigPool, surface: str, speed_mps: float, force_n: float
) -> None:
    rig = sim_rig_pool.get(surface=surface)
    rig.faults.reset()
    spec = AsteriskSpec(speed_mps=speed_mps, stroke_length_m=0.012, accel_mps2=2.0,
                        directions_deg=(0.0, 135.0), pauses=SHORT)  # fmt: skip
    profile = asterisk(spec)
    with ur_arm(rig) as arm:
        result, records = run_on_time(arm, profile, force_n, surface)
    assert result.outcome is Outcome.COMPLETED, result.message
    assert [r.phase for r in records][-1] is Phase.IDLE

    # Force: after settling, within ±0.5 N during slides (40 ms average; raw within ±1 N).
    error = slide_forces(records) - force_n
    assert len(error) > 50
    assert np.abs(moving_average(error, 5)).max() < 0.5
    assert np.abs(error).max() < 1.0

    # Path: each stroke's direction and cruise speed, and how far it went, as planned.
    slides = [s for s in profile.segments if s.phase is Phase.SLIDE]
    assert len(slides) == 4
    for seg in slides:
        at_speed = cruise(seg, records)
        assert len(at_speed) >= 4
        v = np.mean([sensor_velocity(r) for r in at_speed], axis=0)
        heading = math.degrees(math.atan2(v[1], v[0])) % 360
        planned = math.degrees(seg.direction_rad)
        assert abs((heading - planned + 180) % 360 - 180) < 2.0, (heading, planned)
        # within 5 %: after a late cycle the path correction (≤ 0.01 m/s) catches the plan up;
        # the stroke length below holds it to the plan
        assert float(np.hypot(v[0], v[1])) == pytest.approx(seg.peak, rel=0.05)
        inside = [r for r in records if seg.start_s <= r.profile_time_s <= seg.end_s + 0.05]
        moved = np.subtract(inside[-1].state.tcp_pose[:2], inside[0].state.tcp_pose[:2])
        # A late cycle lets the arm run on its last command for that long (the executor reports
        # the longest gap): at 7.5 cm/s one 8 ms cycle late is 0.6 mm, seen beside another test run.
        late_m = seg.peak * max(0.0, result.max_cycle_gap_s - 1.0 / 125.0)
        assert float(np.hypot(*moved)) == pytest.approx(0.012, abs=0.0006 + late_m), result.max_cycle_gap_s
    # Sensor +y is base -y at home: the 135° stroke goes to base -x, -y.
    out_135 = cruise(slides[2], records)[0].state.tcp_speed
    assert out_135[0] < 0 and out_135[1] < 0
    # Back where it started, above the surface.
    np.testing.assert_allclose(records[-1].state.tcp_pose[:3], START[:3], atol=1e-3)


def test_force_limit_stops_and_retracts_within_one_cycle(sim_rig_pool: SimRigPool) -> None:
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()
    # A set-point stepped (1000 N/s) to 3.5 N overshoots a 4 N limit; the approach itself is
    # under its ceiling (docs/safety.md), which no longer lets one drive into the surface.
    # (The ceilings count the wrist FT300's 34 ms reading lag: 0.0097 m/s for the approach under a
    # 4 N limit, 0.0191 m/s for the PID's push.)
    force = ForceConfig(approach_speed_mps=0.008, settle_force_rate_nps=1000.0,
                        pid=PidConfig(kp_mps_per_n=0.05, output_limit_mps=0.015))  # fmt: skip
    config = ExecutorConfig(safety=dataclasses.replace(SAFETY, max_force_n=4.0), force=force)
    with ur_arm(rig) as arm:
        result, records = run(arm, static_hold(StaticSpec(hold_s=1.0)), 3.5, config=config)
    assert result.outcome is Outcome.FORCE_LIMIT
    assert "exceeds the limit 4.0 N" in result.message
    breach = next(i for i, r in enumerate(records) if r.measured_force_n > 4.0)
    # The cycle that saw the breach already commands the retract: up along the normal.
    assert records[breach].phase is Phase.ABORT
    assert records[breach].commanded_twist[2] == pytest.approx(0.05)
    assert np.abs(records[breach].commanded_twist[:2]).max() < 1e-9
    assert all(r.phase is Phase.RETRACT for r in records[breach + 1 :])
    lifted = records[-1].state.tcp_pose[2] - records[breach].state.tcp_pose[2]
    assert lifted >= config.force.retract_distance_m - 0.001
    assert abs(records[-1].measured_force_n) < 0.5


def test_protective_stop_ends_the_maneuver(sim_rig_pool: SimRigPool) -> None:
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.012, directions_deg=(0.0,), pauses=SHORT)
    try:
        with ur_arm(rig) as real:
            arm = StopDuringStroke(real, rig, n=5)
            records: list[CycleRecord] = []
            executor = ManeuverExecutor(arm, CONFIG, on_cycle=records.append)
            result = executor.run(asterisk(spec), 5.0, start_pose=START)
            sent = arm.stroke_commands
    finally:
        rig.faults.reset()
    assert result.outcome is Outcome.PROTECTIVE_STOP
    assert "protective_stopped" in result.message
    assert records[-1].phase is Phase.ABORT
    # Only the cycles before the stop shows in the state (the client lags a cycle) send more.
    assert sent <= 5 + 3
    assert result.max_force_n < CONFIG.safety.max_force_n
