"""Issue 14: the force is zeroed at rest at the start pose before the caller starts recording.

`ManeuverExecutor.run(on_ready=...)` calls back once the arm rests at the start pose with the force
zeroed, with what the zeroing removed (`ForceZero`); the campaign starts the trial's recording
there. Checked against the pure fake arm (virtual time) and on the simulated rig against its world
feed (ground truth).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from maneuvers.arm import UrArm
from maneuvers.campaign import CampaignConfig, CampaignRunner, ConnectedArm, RigEndpoints
from maneuvers.executor import CycleRecord, ExecutorConfig, ManeuverExecutor, Outcome
from maneuvers.force import ForceConfig
from maneuvers.paths import AsteriskSpec, Pauses, Phase, asterisk
from maneuvers.plan import SurfaceSpec, parse_plan
from maneuvers.safety import SafetyLimits
from maneuvers.zeroing import NOTE_NOT_ZEROED, ForceZero, contact_record
from schemas.errors import MetadataError
from schemas.metadata import ContactInfo
from sim.launcher import SimRig
from slipkit.devices import open_robot, open_takktile
from tests.maneuvers.fake_arm import FakeArm
from tests.maneuvers.rigtools import CONFIG, START, rig_ft300, starved, strokes, ur_arm

SAFETY = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
PURE = ExecutorConfig(safety=SAFETY, force=ForceConfig(approach_speed_mps=0.01))
SPEC = AsteriskSpec(
    speed_mps=0.05,
    stroke_length_m=0.01,
    directions_deg=(0.0,),
    pauses=Pauses(before_s=0.2, turn_s=0.1, between_s=0.1, after_s=0.2),
)
HIGH = (0.4, -0.3, 0.25, math.pi, 0.0, 0.0)  # 45 mm above the start pose, like the rig's home


class Ready:
    """An on_ready callback that notes when it came (the records before it) and what it got."""

    def __init__(
        self, records: list[CycleRecord], *, stall_s: float = 0.0, arm: FakeArm | None = None
    ) -> None:
        self.records = records
        self.calls: list[tuple[ForceZero | None, int]] = []
        self.stall_s = stall_s
        self.arm = arm

    def __call__(self, zero: ForceZero | None) -> None:
        self.calls.append((zero, len(self.records)))
        if self.arm is not None and self.stall_s:
            self.arm.clock.sleep(self.stall_s)  # a slow recording start (the tare takes ~1 s)


def _executor(arm: FakeArm, records: list[CycleRecord], config: ExecutorConfig = PURE) -> ManeuverExecutor:
    clock = arm.clock
    return ManeuverExecutor(arm, config, on_cycle=records.append, clock_ns=clock.now, sleep=clock.sleep)


def test_on_ready_comes_at_rest_after_the_zeroing_with_the_offset_it_removed() -> None:
    arm = FakeArm(pose=HIGH)  # the offset (0.8 N) reads as contact until zeroed
    records: list[CycleRecord] = []
    ready = Ready(records, stall_s=2.0, arm=arm)
    start = (0.4, -0.3, 0.205, math.pi, 0.0, 0.0)
    result = _executor(arm, records).run(asterisk(SPEC), 5.0, start_pose=start, on_ready=ready)
    assert result.outcome is Outcome.COMPLETED, result.message
    ((zero, before),) = ready.calls
    assert zero is not None
    assert zero.offset_normal_n == pytest.approx(arm.offset_n, abs=1e-9)
    assert zero.offset[2] == pytest.approx(arm.offset_n, abs=1e-9) and zero.spread_n < 1e-9
    assert zero.readings == round(PURE.zero_settle_s / PURE.period_s)
    moved, after = records[:before], records[before:]
    assert min(r.measured_force_n for r in moved) == pytest.approx(arm.offset_n)  # unzeroed, in the air
    assert moved[-1].state.tcp_pose[2] == pytest.approx(start[2], abs=PURE.move_tolerance_m)
    assert all(r.stamp_ns >= zero.stamp_ns for r in after)
    first = after[0]  # still in the air: the zeroed force reads nothing
    assert first.phase is Phase.APPROACH and abs(first.measured_force_n) < 1e-9
    assert first.state.tcp_pose[2] > arm.surface_z_m
    # The recording (from on_ready) holds every cycle the result counts; the slow start restarted
    # the arm's program and watchdog (prepare) before the approach.
    assert result.cycles == len(after)
    kinds = [k for k, _ in arm.commands]
    assert kinds.count("prepare") == 2 and kinds.index("zero") < len(kinds) - kinds[::-1].index("prepare")


def test_no_on_ready_when_the_move_to_the_start_pose_fails() -> None:
    arm = FakeArm(pose=HIGH)
    arm.refuse = True
    records: list[CycleRecord] = []
    ready = Ready(records)
    result = _executor(arm, records).run(asterisk(SPEC), 5.0, start_pose=START, on_ready=ready)
    assert result.outcome is Outcome.REFUSED
    assert ready.calls == [] and ("zero", ()) not in arm.commands


def test_without_zeroing_on_ready_gets_none() -> None:
    arm = FakeArm()
    arm.offset_n = 0.0  # unzeroed, an offset would be taken for contact at once
    records: list[CycleRecord] = []
    ready = Ready(records)
    config = ExecutorConfig(safety=SAFETY, force=PURE.force, zero_force_sensor=False)
    result = _executor(arm, records, config).run(asterisk(SPEC), 5.0, start_pose=START, on_ready=ready)
    assert [zero for zero, _ in ready.calls] == [None]
    assert ("zero", ()) not in arm.commands
    assert result.outcome is Outcome.COMPLETED, result.message


def test_the_contact_record_round_trips_and_refuses_what_contradicts_itself() -> None:
    zero = ForceZero(stamp_ns=123, offset=(0.1, 0.2, 0.7, 0.0, 0.0, 0.01), offset_normal_n=0.7,
                     spread_n=0.04, readings=12)  # fmt: skip
    record = contact_record(zero)
    assert record.rule == "force_and_barometers" and record.force_zeroed
    assert record.zeroed_stamp_ns == 123 and record.offset_normal_n == 0.7 and record.zeroed_at
    assert ContactInfo.from_record(record.to_record()) == record
    unzeroed = contact_record(None)
    assert unzeroed.rule == "barometers" and not unzeroed.force_zeroed and unzeroed.note == NOTE_NOT_ZEROED
    assert ContactInfo.from_record(unzeroed.to_record()) == unzeroed
    with pytest.raises(MetadataError, match=r"contact\.rule 'barometers' needs force_zeroed false"):
        ContactInfo(rule="barometers", force_zeroed=True, zeroed_stamp_ns=1)
    with pytest.raises(MetadataError, match=r"contact\.rule must be one of"):
        ContactInfo(rule="force")
    with pytest.raises(MetadataError, match=r"contact\.zeroed_stamp_ns must be > 0"):
        ContactInfo(rule="force_and_barometers", force_zeroed=True)
    with pytest.raises(MetadataError, match=r"contact\.offset must be 6 finite numbers"):
        ContactInfo.from_record(record.to_record() | {"offset": "[1, NaN]"})
    with pytest.raises(MetadataError, match="contact lacks rule"):
        ContactInfo.from_record({"force_zeroed": "false"})


@pytest.mark.slow
def test_on_the_rig_the_force_reads_zero_in_the_air_once_ready(sim_rig: SimRig) -> None:
    """From home (45 mm up, the sensor's offset unzeroed after the reset) to the start pose: the
    samples before on_ready carry the offset; after it, in the air by the world's ground truth,
    the force reads noise only."""
    for attempt in range(3):  # a run the loaded machine starved is repeated (rigtools.starved)
        records: list[CycleRecord] = []
        ready = Ready(records)
        with sim_rig.feed() as feed, ur_arm(sim_rig) as arm:
            executor = ManeuverExecutor(arm, CONFIG, on_cycle=records.append)
            result = executor.run(strokes(0.05, (0.0,)), 5.0, start_pose=START, on_ready=ready)
            world = feed.history()
        if not starved(result) or attempt == 2:
            break
    assert result.outcome is Outcome.COMPLETED, result.message
    ((zero, before),) = ready.calls
    assert zero is not None and zero.readings > 0
    offset = np.mean([r.measured_force_n for r in records[before - zero.readings : before]])
    assert zero.offset_normal_n == pytest.approx(offset, abs=1e-9)
    assert abs(zero.offset_normal_n) > 0.3, "the reset rig's sensor offset should show before zeroing"
    stamps = np.array([w.stamp_ns for w in world])
    in_contact = np.array([w.in_contact for w in world])

    def touching(stamp_ns: int) -> bool:
        return bool(in_contact[max(0, int(np.searchsorted(stamps, stamp_ns)) - 1)])

    airborne = [r for r in records[before:] if r.phase is Phase.APPROACH and not touching(r.stamp_ns)]
    assert len(airborne) > 10  # the approach's first 5 mm, in the air
    assert all(r.stamp_ns >= zero.stamp_ns for r in airborne)
    assert max(abs(r.measured_force_n) for r in airborne) < 0.3  # noise (0.05 N rms), no offset


class _RefusesMoves(UrArm):
    """The real client on the rig, but the controller refuses every moveL (as a pendant may)."""

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        return False


@pytest.mark.slow
def test_a_trial_ended_before_its_recording_began_leaves_no_file(sim_rig: SimRig, tmp_path: Path) -> None:
    """The move to the start pose is refused: nothing was recorded, so nothing is set aside."""

    def open_arm() -> ConnectedArm:
        arm = _RefusesMoves(sim_rig.robot_host)
        arm.connect()
        return arm

    @contextlib.contextmanager
    def provide(surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        yield RigEndpoints(robot_url=sim_rig.robot_url, takktile_url=sim_rig.takktile_url, open_arm=open_arm,
                           open_takktile=lambda: open_takktile(sim_rig.takktile_url),
                           open_robot=lambda: open_robot(sim_rig.robot_url),
                           **rig_ft300(sim_rig))  # fmt: skip

    plan = parse_plan({
        "name": "r", "surfaces": ["planar"], "forces": [5.0], "output": {"directory": str(tmp_path)},
        "rig": {"start_pose": list(START),
                "safety": {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
                "force": {"approach_speed_mps": 0.01}},
        "maneuvers": [{"kind": "static", "hold_s": 0.5}],
    })  # fmt: skip
    (report,) = CampaignRunner(plan, CampaignConfig(out_dir=tmp_path), provide).run()
    assert report.status == "aborted" and report.path is None
    assert report.result is not None and report.result.outcome is Outcome.REFUSED
    assert "refused moveL" in report.message
    assert sorted(p.name for p in tmp_path.rglob("*.mcap*")) == []
