"""The jogger's logic on the pure fake arm (virtual clock: one `run_cycle` is one 8 ms controller
cycle): the dead-man, release, the force limit, the workspace, steps, faults and the thread."""

from __future__ import annotations

import dataclasses
import re
import threading
from collections.abc import Sequence

import numpy as np
import pytest

from maneuvers.arm import DelegatingArm
from maneuvers.ceilings import approach_model, check_executor
from maneuvers.errors import ManeuverError, SafetyError
from maneuvers.executor import ExecutorConfig, ManeuverExecutor
from maneuvers.force_sources import FT300_READING_LAG_S
from maneuvers.jog import JogConfig, Jogger, JogStatus, check_jog, press_limit_n
from maneuvers.safety import SafetyLimits
from tests.maneuvers.fake_arm import FakeArm

DOWN = (0.0, 0.0, -1.0)  # base -z: into the surface below the fingertip (sensor +z)
UP = (0.0, 0.0, 1.0)
PLUS_X = (1.0, 0.0, 0.0)
LIMITS = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
EXECUTOR = ExecutorConfig(safety=LIMITS)
CYCLE_S = EXECUTOR.period_s


def zeroed_arm(**kwargs: float) -> FakeArm:
    arm = FakeArm(**kwargs)  # type: ignore[arg-type]
    arm.zero_force_sensor()  # out of contact, as the console does before jogging
    arm.commands.clear()
    return arm


def jogger(arm: FakeArm, limits: ExecutorConfig | SafetyLimits = EXECUTOR, **config: float) -> Jogger:
    """A jogger on the fake arm's virtual clock, driven cycle by cycle by the test."""
    return Jogger(
        arm, limits, JogConfig(**config), clock_ns=arm.clock.now, sleep=arm.clock.sleep, start=False
    )


def cycles(jog: Jogger, n: int) -> list[JogStatus]:
    return [jog.run_cycle() for _ in range(n)]


def hold_for(jog: Jogger, direction: Sequence[float], seconds: float) -> JogStatus:
    """Hold, renewing every cycle (a key-repeat faster than any terminal's), until the jogger
    stops accepting."""
    status = jog.status()
    for _ in range(round(seconds / CYCLE_S)):
        if not jog.hold(direction):
            break
        status = jog.run_cycle()
    return status


def speed_of(arm: FakeArm) -> float:
    return float(np.linalg.norm(arm.velocity[:3]))


# ---- configuration --------------------------------------------------------------------------


def test_the_speed_ceiling_is_the_approach_ceiling() -> None:
    ceiling = approach_model(EXECUTOR).ceiling_mps
    check_jog(JogConfig(speed_mps=ceiling), EXECUTOR)
    with pytest.raises(
        SafetyError, match=r"^jog\.speed_mps: 0\.05 m/s exceeds the approach-speed ceiling 0\.0378"
    ):
        check_jog(JogConfig(speed_mps=0.05), EXECUTOR)
    with pytest.raises(
        SafetyError, match=r"jog\.decel_mps2: 1 m/s² is below the executor's stop deceleration 2"
    ):
        Jogger(FakeArm(), EXECUTOR, JogConfig(decel_mps2=1.0))
    with pytest.raises(SafetyError, match=r"^jog\.step_m: 0\.02 m exceeds the ceiling 0\.01 m"):
        JogConfig(step_m=0.02)
    with pytest.raises(SafetyError, match=r"^jog\.deadman_s: 1 s is outside 0\.02\.\.0\.5 s"):
        JogConfig(deadman_s=1.0)
    with pytest.raises(ManeuverError, match=r"^jog\.speed_mps must be positive"):
        JogConfig(speed_mps=0.0)
    jog = jogger(zeroed_arm())
    with pytest.raises(SafetyError, match=r"The jog speed 0\.1 m/s exceeds the approach-speed ceiling"):
        jog.hold(PLUS_X, 0.1)
    with pytest.raises(ManeuverError, match=r"non-zero base-frame"):
        jog.hold((0.0, 0.0, 0.0))


def test_the_press_limit_keeps_the_model_peak_at_the_force_limit() -> None:
    model = approach_model(EXECUTOR)
    assert press_limit_n(model, 0.0) == pytest.approx(10.0)
    assert press_limit_n(model, model.ceiling_mps) == pytest.approx(model.contact_threshold_n)
    assert 8.5 < press_limit_n(model, 0.005) < 9.5  # the default jog speed stops about 0.9 N early


class LaggingArm(FakeArm):
    """The fake arm with its force reported as late as a wrist sensor's (a `SensorArm` on the FT300)."""

    force_lag_s = FT300_READING_LAG_S


def test_a_wrist_sensors_reading_lag_lowers_the_press_limit_and_the_ceiling() -> None:
    """The jogger on an arm whose force comes late (the FT300: 34.3 ms) counts that lag, whatever
    the configuration says, so the force limit holds for the true force, not only for the reading."""
    jog = jogger(LaggingArm())
    assert jog.executor.force_lag_s == FT300_READING_LAG_S
    wrapped = DelegatingArm(LaggingArm())  # any wrapper (the console's borrowed arm) keeps the lag
    assert ManeuverExecutor(wrapped, EXECUTOR).config.force_lag_s == FT300_READING_LAG_S
    lagged = approach_model(jog.executor)
    assert lagged.delay_s == pytest.approx(approach_model(EXECUTOR).delay_s + FT300_READING_LAG_S)
    assert 7.4 < press_limit_n(lagged, 0.005) < 7.9  # 0.9 N earlier without the lag
    with pytest.raises(
        SafetyError, match=r"^jog\.speed_mps: 0\.03 m/s exceeds the approach-speed ceiling 0\.0191"
    ):
        jogger(LaggingArm(), speed_mps=0.03)
    # The executor takes it the same way: an approach fine for the controller's own force is
    # refused on the lagging one.
    fast = dataclasses.replace(EXECUTOR, force=dataclasses.replace(EXECUTOR.force, approach_speed_mps=0.03))
    assert ManeuverExecutor(FakeArm(), fast).config.force_lag_s == 0.0
    assert ManeuverExecutor(LaggingArm(), fast).config.force_lag_s == FT300_READING_LAG_S
    with pytest.raises(
        SafetyError, match=r"approach_speed_mps: 0\.03 m/s exceeds the approach-speed ceiling 0\.0191"
    ):
        check_executor(ManeuverExecutor(LaggingArm(), fast).config)


# ---- the dead-man and release ---------------------------------------------------------------


def test_a_hold_that_is_not_renewed_stops_the_arm_at_the_dead_man_timeout() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    status = hold_for(jog, PLUS_X, 0.2)
    assert status.jogging and speed_of(arm) == pytest.approx(0.005)
    assert jog.hold(PLUS_X)  # the last renewal
    for status in cycles(jog, round(0.24 / CYCLE_S)):  # within the timeout it goes on
        assert status.jogging and status.reason == ""
    later = cycles(jog, 3)
    assert not later[-1].jogging
    assert later[-1].reason == "dead-man: the hold was not renewed within 0.25 s"
    assert arm.commands[-1][0] == "stop"
    cycles(jog, 2)
    assert speed_of(arm) == 0.0
    assert not jog.status().moving


def test_release_stops_in_the_next_cycle() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    hold_for(jog, PLUS_X, 0.1)
    jog.release()
    sent = len(arm.commands)
    status = jog.run_cycle()
    assert arm.commands[sent:] == [("stop", ())]
    assert not status.jogging and status.reason == ""
    cycles(jog, 2)
    assert speed_of(arm) == 0.0


def test_stop_from_another_thread_stops_at_once() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    hold_for(jog, PLUS_X, 0.1)
    other = threading.Thread(target=jog.stop)
    other.start()
    other.join()
    assert arm.commands[-1] == ("stop", ())
    sent = len(arm.commands)
    cycles(jog, 3)
    assert all(c[0] != "speed" for c in arm.commands[sent:])  # the hold is cancelled too


# ---- the force limit ------------------------------------------------------------------------


def test_pressing_into_the_surface_stops_before_the_force_limit_and_only_lifting_is_allowed() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    model = approach_model(EXECUTOR)
    press_at = press_limit_n(model, 0.005)
    forces: list[float] = []
    for _ in range(round(3.0 / CYCLE_S)):  # 5 mm to the surface, then into it
        assert jog.hold(DOWN)
        sent = len(arm.commands)
        status = jog.run_cycle()
        forces.append(status.normal_force_n)
        if status.normal_force_n >= press_at:
            assert arm.commands[sent:] == [("stop", ())]  # in the cycle that read it
            break
    else:
        pytest.fail(f"never pressed to {press_at:.2f} N (max {max(forces):.2f} N)")
    assert any(f > EXECUTOR.force.contact_threshold_n for f in forces)
    assert status.contact and status.lift_only and not status.jogging
    assert status.reason.startswith("force limit: ")
    cycles(jog, 3)
    assert arm.force_n < EXECUTOR.safety.max_force_n
    # Pressing on, or sliding sideways, is refused; no speedL goes out.
    sent = len(arm.commands)
    hold_for(jog, DOWN, 0.1)
    hold_for(jog, PLUS_X, 0.1)
    assert all(c[0] != "speed" for c in arm.commands[sent:])
    assert "only motion away from the surface" in jog.status().reason
    assert jog.step(DOWN)  # a tap into the surface: refused, and dropped (not kept for later)
    cycles(jog, 2)
    arm.position[2] += 0.003  # out of contact without a request (the pendant moved it, say)
    assert not cycles(jog, 3)[-1].lift_only
    assert all(c[0] != "speed" for c in arm.commands[sent:])
    arm.position[2] -= 0.003
    # Lifting off is allowed, and out of contact jogging down is again.
    status = hold_for(jog, UP, 1.0)
    assert status.jogging and arm.commands[-1][0] == "speed" and arm.commands[-1][1][2] > 0
    assert not status.contact and not status.lift_only
    status = hold_for(jog, DOWN, 0.05)
    assert status.jogging and arm.commands[-1][1][2] < 0


def test_a_force_above_the_limit_stops_in_the_cycle_that_reads_it() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    arm.surface_z_m = 0.2049  # just touching: 0.5 N
    hold_for(jog, PLUS_X, 0.1)
    arm.surface_z_m += 0.0025  # a step in the surface: +12.5 N at once
    assert jog.hold(PLUS_X)
    sent = len(arm.commands)
    status = jog.run_cycle()
    assert status.normal_force_n > EXECUTOR.safety.max_force_n
    assert arm.commands[sent:] == [("stop", ())]
    assert status.reason
    assert re.fullmatch(
        r"force limit: The normal force 1\d\.\d\d N exceeds the limit 10\.0 N\.", status.reason
    )
    assert status.lift_only and status.running  # not a fault: the operator lifts off
    sent = len(arm.commands)
    hold_for(jog, PLUS_X, 0.05)
    assert all(c[0] != "speed" for c in arm.commands[sent:])
    status = hold_for(jog, UP, 0.05)
    assert arm.commands[-1][0] == "speed" and arm.commands[-1][1][2] > 0


# ---- the workspace --------------------------------------------------------------------------


def test_a_hold_towards_the_workspace_edge_stops_inside_it() -> None:
    arm = zeroed_arm()
    limits = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.403, -0.1, 0.45))
    jog = jogger(arm, limits)
    status = hold_for(jog, PLUS_X, 1.5)  # 7.5 mm of holding towards an edge 3 mm away
    assert not status.jogging
    assert status.reason
    assert status.reason.startswith("would leave the workspace: x = 0.40")
    assert "above the workspace maximum 0.4030 m" in status.reason
    cycles(jog, 3)
    assert 0.4025 < arm.position[0] <= 0.403
    assert speed_of(arm) == 0.0
    status = hold_for(jog, (-1.0, 0.0, 0.0), 0.1)  # away from the edge: allowed
    assert status.jogging and arm.commands[-1][1][0] < 0


def test_a_step_moves_its_distance_and_a_step_outside_the_box_is_refused() -> None:
    arm = zeroed_arm()
    limits = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.405, -0.1, 0.45))
    jog = jogger(arm, limits)
    jog.run_cycle()
    assert jog.step(PLUS_X)
    for status in cycles(jog, round(1.0 / CYCLE_S)):
        assert status.speed_mps <= 0.005 + 1e-9
    assert arm.position[0] == pytest.approx(0.401, abs=5e-5)
    assert speed_of(arm) == 0.0 and not jog.status().jogging
    with pytest.raises(
        SafetyError, match=r"^The step target lies outside the workspace: x = 0\.4110 m is above"
    ):
        jog.step(PLUS_X, 0.01)
    assert jog.status().reason.startswith("The step target")
    sent = len(arm.commands)
    cycles(jog, 3)
    assert all(c[0] != "speed" for c in arm.commands[sent:])
    with pytest.raises(SafetyError, match=r"^The jog step: 0\.02 m exceeds the ceiling 0\.01 m"):
        jog.step(PLUS_X, 0.02)


# ---- faults ---------------------------------------------------------------------------------


class FailingArm(FakeArm):
    """Raises from `speed` once `fail_after` speedL calls went through (a driver bug, a lost link)."""

    def __init__(self, fail_after: int, *, stop_fails: bool = False) -> None:
        super().__init__()
        self.fail_after = fail_after
        self.stop_fails = stop_fails

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        if sum(c[0] == "speed" for c in self.commands) >= self.fail_after:
            raise RuntimeError("speedL exploded")
        return super().speed(twist, accel_mps2)

    def stop(self, decel_mps2: float) -> bool:
        if self.stop_fails:
            self.commands.append(("stop-failed", ()))
            raise ConnectionError("the control link is gone")
        return super().stop(decel_mps2)


def test_an_exception_in_the_arm_stops_it_and_ends_jogging() -> None:
    arm = FailingArm(fail_after=5)
    jog = jogger(arm)
    status = hold_for(jog, PLUS_X, 0.1)
    assert status.fault == "RuntimeError: speedL exploded"
    assert not status.running
    assert arm.commands[-1] == ("stop", ())
    arm.clock.sleep(0.02)  # a faulted jogger's cycles do nothing: let the arm's time pass
    assert speed_of(arm) == 0.0
    assert not jog.hold(PLUS_X)  # nothing more is accepted


def test_when_even_the_stop_fails_the_dashboard_stops_the_arm() -> None:
    arm = FailingArm(fail_after=5, stop_fails=True)
    jog = jogger(arm)
    hold_for(jog, PLUS_X, 0.1)
    assert arm.commands[-2:] == [("stop-failed", ()), ("halt", ())]
    assert jog.status().fault == "RuntimeError: speedL exploded"


def test_a_protective_stop_ends_jogging() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    hold_for(jog, PLUS_X, 0.1)
    arm.safety_bits |= 0b100
    status = jog.run_cycle()
    assert status.fault == "The controller stopped the arm (protective_stopped)."
    assert not jog.hold(PLUS_X)


def test_a_stalled_controller_stream_ends_jogging_through_the_dashboard() -> None:
    arm = zeroed_arm()
    jog = jogger(arm)
    hold_for(jog, PLUS_X, 0.1)
    arm.frozen = True
    status = hold_for(jog, PLUS_X, 0.4)
    assert status.fault == "The controller sent no new state for 0.250 s."
    assert arm.commands[-1] == ("halt", ())


# ---- the thread -----------------------------------------------------------------------------


def test_the_thread_stops_the_arm_on_an_exception_and_close_joins_it() -> None:
    arm = FailingArm(fail_after=3)
    jog = jogger(arm)
    assert jog.hold(PLUS_X)
    jog.start()  # on the virtual clock: the hold lasts 31 cycles, more than 3 speedLs
    assert jog._thread is not None
    jog._thread.join(5.0)
    assert not jog._thread.is_alive()
    assert jog.status().fault == "RuntimeError: speedL exploded"
    assert arm.commands[-1] == ("stop", ())
    jog.close()


def test_close_ends_the_thread_with_the_arm_stopped() -> None:
    arm = zeroed_arm()
    with jogger(arm) as jog:
        jog.start()
        assert jog.hold(PLUS_X)
    assert jog._thread is not None and not jog._thread.is_alive()
    assert arm.commands[-1] == ("stop", ())
    assert not jog.status().running
    assert not jog.hold(PLUS_X)
