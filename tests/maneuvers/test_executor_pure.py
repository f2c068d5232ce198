"""Executor logic against a pure fake arm (virtual time); rig tests use the real client."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from maneuvers.arm import base_to_sensor, sensor_to_base
from maneuvers.errors import SafetyError
from maneuvers.executor import CycleRecord, ExecutionResult, ExecutorConfig, ManeuverExecutor, Outcome
from maneuvers.force import ForceConfig
from maneuvers.paths import AsteriskSpec, Pauses, PendulumSpec, Phase, asterisk, pendulum
from maneuvers.safety import SafetyLimits
from tests.maneuvers.fake_arm import FakeArm

SAFETY = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
CONFIG = ExecutorConfig(safety=SAFETY, force=ForceConfig(approach_speed_mps=0.01))
PAUSES = Pauses(before_s=0.3, turn_s=0.1, between_s=0.1, after_s=0.3)


def _run(
    arm: FakeArm,
    profile_spec: AsteriskSpec | PendulumSpec,
    target: float = 5.0,
    config: ExecutorConfig = CONFIG,
    on_cycle: Callable[[CycleRecord], None] | None = None,
) -> tuple[ExecutionResult, list[CycleRecord]]:
    records: list[CycleRecord] = []

    def sink(r: CycleRecord) -> None:
        records.append(r)
        if on_cycle is not None:
            on_cycle(r)

    ex = ManeuverExecutor(arm, config, on_cycle=sink, clock_ns=arm.clock.now, sleep=arm.clock.sleep)
    profile = asterisk(profile_spec) if isinstance(profile_spec, AsteriskSpec) else pendulum(profile_spec)
    return ex.run(profile, target), records


def test_frames_home_orientation() -> None:
    home = (0.4, -0.3, 0.25, math.pi, 0.0, 0.0)
    # sensor +x = base +x, sensor +y = base -y, sensor +z (normal) = base -z.
    np.testing.assert_allclose(sensor_to_base([1, 0, 0, 0, 0, 0], home), [1, 0, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(sensor_to_base([0, 1, 0, 0, 0, 0], home), [0, -1, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(sensor_to_base([0, 0, 1, 0, 0, 1], home), [0, 0, -1, 0, 0, -1], atol=1e-12)
    twist = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    np.testing.assert_allclose(base_to_sensor(sensor_to_base(twist, home), home), twist, atol=1e-12)


def test_completes_and_holds_force_on_a_plane() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.01, directions_deg=(0.0, 90.0), pauses=PAUSES)
    result, records = _run(arm, spec)
    assert result.outcome is Outcome.COMPLETED, result.message
    phases = [r.phase for r in records]
    assert phases[0] in (Phase.APPROACH,)
    assert Phase.SETTLE in phases and Phase.SLIDE in phases and Phase.RETRACT in phases
    assert phases[-1] is Phase.IDLE
    slides = [r for r in records if r.phase is Phase.SLIDE]
    assert max(abs(r.measured_force_n - 5.0) for r in slides) < 0.3
    assert {r.stroke_index for r in slides} == {0, 1}
    # Stroke 1 goes along sensor +y = base -y at home orientation.
    out = [r for r in slides if r.stroke_index == 1 and r.stroke_direction_rad == pytest.approx(math.pi / 2)]
    assert all(r.commanded_twist[1] <= 0 for r in out)
    # Back at the start pose, above the surface.
    np.testing.assert_allclose(arm.position, [0.4, -0.3, 0.205], atol=1e-3)
    assert arm.force_n == 0.0


def test_force_limit_stops_and_retracts_in_the_same_cycle() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.02, directions_deg=(0.0,), pauses=PAUSES)
    raised = False

    def bump(r: CycleRecord) -> None:
        nonlocal raised
        if r.phase is Phase.SLIDE and not raised:
            arm.surface_z_m += 0.002  # a step in the surface: +10 N at once
            raised = True

    result, records = _run(arm, spec, on_cycle=bump)
    assert result.outcome is Outcome.FORCE_LIMIT
    assert "exceeds the limit 10.0 N" in result.message
    breach = next(i for i, r in enumerate(records) if r.measured_force_n > 10.0)
    assert records[breach].phase is Phase.ABORT
    # The breach cycle's command already moves away along the normal (base +z at home).
    assert records[breach].commanded_twist[2] > 0
    assert records[breach].commanded_twist[0] == pytest.approx(0.0, abs=1e-9)
    assert all(r.phase is Phase.RETRACT for r in records[breach + 1 :])
    assert arm.force_n == 0.0
    assert arm.commands[-1][0] == "stop"


def test_protective_stop_ends_without_further_commands() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.02, directions_deg=(0.0, 90.0), pauses=PAUSES)
    sent_at_stop: list[int] = []

    def pstop(r: CycleRecord) -> None:
        if r.phase is Phase.SLIDE and not sent_at_stop:
            arm.safety_bits |= 0b100
            sent_at_stop.append(len(arm.commands))

    result, records = _run(arm, spec, on_cycle=pstop)
    assert result.outcome is Outcome.PROTECTIVE_STOP
    assert "protective_stopped" in result.message
    assert records[-1].phase is Phase.ABORT
    # At most the command of the cycle that was under way; nothing after the stop was seen.
    assert len(arm.commands) <= sent_at_stop[0] + 1


def test_connection_loss_ends_the_maneuver() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.02, directions_deg=(0.0,), pauses=PAUSES)

    def drop(r: CycleRecord) -> None:
        if r.phase is Phase.SLIDE:
            arm.connected = False

    result, _ = _run(arm, spec, on_cycle=drop)
    assert result.outcome is Outcome.CONNECTION_LOST
    # The controller would keep the last speedL: it is stopped through the independent path.
    assert arm.commands[-1] == ("halt", ())
    assert "stopped through the dashboard server" in result.message


def test_stale_controller_counts_as_lost() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.02, directions_deg=(0.0,), pauses=PAUSES)

    def freeze(r: CycleRecord) -> None:
        if r.phase is Phase.SLIDE:
            arm.frozen = True

    result, _ = _run(arm, spec, on_cycle=freeze)
    assert result.outcome is Outcome.CONNECTION_LOST
    assert "no new state" in result.message


def test_no_contact_returns_to_start() -> None:
    arm = FakeArm(surface_z_m=0.10)  # far below: the approach runs out
    spec = AsteriskSpec(speed_mps=0.05, directions_deg=(0.0,), pauses=PAUSES)
    cfg = ExecutorConfig(
        safety=SafetyLimits(workspace_min_m=(0.2, -0.5, 0.05), workspace_max_m=(0.6, -0.1, 0.45)),
        force=ForceConfig(approach_speed_mps=0.01, approach_max_travel_m=0.01),
    )
    result, _ = _run(arm, spec, config=cfg)
    assert result.outcome is Outcome.NO_CONTACT
    assert "No contact within 10 mm" in result.message
    np.testing.assert_allclose(arm.position, [0.4, -0.3, 0.205], atol=1e-3)


def test_refused_command_ends_the_maneuver() -> None:
    arm = FakeArm()
    arm.refuse = True
    result, _ = _run(arm, AsteriskSpec(speed_mps=0.05, directions_deg=(0.0,), pauses=PAUSES))
    assert result.outcome is Outcome.REFUSED
    assert "refused speedL" in result.message
    assert "did not answer ready" in result.message  # its program runs: it was not ready in time


def test_a_refusal_says_when_the_control_program_has_stopped() -> None:
    """ur-rtde refuses every command once the controller's program stopped (the RTDE watchdog
    after a host that fell silent, or the pendant): the message says so instead of only 'refused'."""
    arm = FakeArm()
    arm.program_running = False
    result, _ = _run(arm, AsteriskSpec(speed_mps=0.05, directions_deg=(0.0,), pauses=PAUSES))
    assert result.outcome is Outcome.REFUSED
    assert "refused speedL: its control program is not running" in result.message, result.message


def test_workspace_box_is_checked_before_moving() -> None:
    arm = FakeArm(pose=(0.59, -0.3, 0.205, math.pi, 0, 0))
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.02, directions_deg=(0.0,), pauses=PAUSES)
    with pytest.raises(SafetyError, match=r"reach lies outside the workspace: x = 0\.6100 m"):
        _run(arm, spec)
    assert arm.commands == []


def test_pendulum_rotates_about_the_contact_point() -> None:
    arm = FakeArm()
    spec = PendulumSpec(angular_speed_radps=1.0, amplitude_rad=0.3, pauses=PAUSES)
    result, records = _run(arm, spec)
    assert result.outcome is Outcome.COMPLETED, result.message
    rot = [r for r in records if r.phase is Phase.ROTATE]
    assert rot
    # About the normal only (base z at home), no tangential motion of the TCP.
    assert max(abs(r.commanded_twist[0]) + abs(r.commanded_twist[1]) for r in rot) < 1e-9
    assert max(abs(r.commanded_twist[5]) for r in rot) == pytest.approx(1.0, abs=1e-3)
    assert max(abs(r.measured_force_n - 5.0) for r in rot) < 0.3


def _interrupt_mid_slide(arm: FakeArm, second_after: int | None) -> Callable[[CycleRecord], None]:
    """A cycle callback that raises KeyboardInterrupt (as the CLI raises SIGTERM/SIGHUP/Ctrl-C)
    mid-slide, and again `second_after` cycles later if given."""
    seen = {"slide": 0, "after": 0}

    def on_cycle(r: CycleRecord) -> None:
        if seen["slide"] >= 0 and r.phase is Phase.SLIDE:
            seen["slide"] += 1
            if seen["slide"] == 20:
                seen["slide"] = -1
                raise KeyboardInterrupt
        elif seen["slide"] < 0 and second_after is not None:
            seen["after"] += 1
            if seen["after"] == second_after:
                raise KeyboardInterrupt

    return on_cycle


def test_an_interrupt_mid_slide_halts_then_lifts_the_fingertip_off() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.01, directions_deg=(0.0,), pauses=PAUSES)
    with pytest.raises(KeyboardInterrupt):
        _run(arm, spec, on_cycle=_interrupt_mid_slide(arm, None))
    kinds = [kind for kind, _ in arm.commands]
    halt_at = kinds.index("stop", kinds.index("speed"))
    assert "move" in kinds[halt_at:]  # the lift came after the halt
    assert arm.force_n == 0.0 and not arm.command.any()
    assert arm.position[2] == pytest.approx(0.200 + 0.01 - 0.001, abs=2e-3)  # lifted ~10 mm


def test_a_second_interrupt_cuts_the_lift_short_and_halts_again() -> None:
    arm = FakeArm()
    spec = AsteriskSpec(speed_mps=0.05, stroke_length_m=0.01, directions_deg=(0.0,), pauses=PAUSES)
    with pytest.raises(KeyboardInterrupt):
        _run(arm, spec, on_cycle=_interrupt_mid_slide(arm, 3))
    kinds = [kind for kind, _ in arm.commands]
    lift = kinds.index("move", kinds.index("stop", kinds.index("speed")))
    assert "stop" in kinds[lift:]  # halted again after the second interrupt
    assert arm.target is None and not arm.command.any()
    assert arm.position[2] < 0.205  # the lift did not finish
