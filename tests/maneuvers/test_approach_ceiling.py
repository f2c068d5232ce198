"""The approach-speed ceiling (docs/safety.md): every approach speed a plan may give keeps the
fingertip under 10 N on the stiffest surface, measured on the simulated rig with the real executor
and the real ur-rtde client; the model behind the ceiling bounds the emulator's own contact law."""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np
import pytest
from hypothesis import Phase as Stage
from hypothesis import example, given, settings
from hypothesis import strategies as st

from maneuvers.ceilings import (
    CONTACT_DAMPING_N_S_PER_M,
    HERTZ_K_N_PER_M15,
    SLOWEST_CONTROLLER_HZ,
    ApproachModel,
    approach_model,
)
from maneuvers.errors import PlanError
from maneuvers.executor import CycleRecord, ExecutionResult, ManeuverExecutor, Outcome
from maneuvers.paths import Phase
from maneuvers.plan import Plan, parse_plan
from recorder.limits import FORCE_CEILING_N
from sim.feed import FeedClient, WorldSample
from sim.world import WorldConfig
from sim.world_geometry import SURFACES, Surface
from tests.conftest import SimRigPool
from tests.maneuvers.rigtools import START, STARVED_S, ur_arm

#: The plan the dry run sees on the simulated rig (its defaults for every executor setting).
PLAN: dict[str, Any] = {
    "name": "approach",
    "surfaces": ["planar"],
    "forces": [7.5],  # the thesis's highest set-point
    "rig": {
        "start_pose": list(START),
        "safety": {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
        "force": {"approach_speed_mps": 0.005},
    },
    "maneuvers": [{"kind": "static", "hold_s": 0.2}],
}


def plan_with(speed_mps: float) -> Plan:
    data = copy.deepcopy(PLAN)
    data["rig"]["force"]["approach_speed_mps"] = speed_mps
    return parse_plan(data)


CEILING_MPS = approach_model(plan_with(0.005).rig.executor).ceiling_mps


def test_the_ceiling_is_what_the_dry_run_accepts() -> None:
    # 10 N, 0.5 N threshold, 125 Hz, one cycle latency, 2 m/s², and the FT300's 34.3 ms reading lag
    assert 0.018 < CEILING_MPS < 0.02
    assert plan_with(CEILING_MPS).rig.executor.force.approach_speed_mps == CEILING_MPS
    with pytest.raises(PlanError, match=r"^plan\.rig\.force\.approach_speed_mps: 0\.0192 m/s exceeds"):
        plan_with(0.0192)
    with pytest.raises(PlanError, match=r"approach-speed ceiling 0\.0191 m/s \(at 0\.25 m/s .* 244 N"):
        plan_with(0.25)  # issue 13 item 3: 172.5 N measured on the simulated rig


def test_the_force_source_sets_the_reaction_delay() -> None:
    """The FT300 reports a force up to 34.3 ms late (a 10 ms sample period, 8.3 ms on the line, the
    adapter's 16 ms latency timer): the model waits for it. The controller's own estimate comes in
    its state: the delay is the two control cycles alone, and the ceiling is higher."""
    assert plan_with(0.005).rig.executor.force_lag_s == pytest.approx(0.01 + 16 * 10 / 19200 + 0.016)
    data = copy.deepcopy(PLAN)
    data["rig"]["force_sensor"] = {"source": "tcp"}
    data["rig"]["controller"] = "e-series"  # its built-in sensor resolves the thesis's 7.5 N
    data["rig"]["force"]["contact_threshold_n"] = 5.1  # above its noise (3σ)
    tcp = parse_plan(data).rig.executor
    assert tcp.force_lag_s == 0.0
    assert approach_model(tcp).delay_s == pytest.approx(2 / 125)
    assert approach_model(plan_with(0.005).rig.executor).delay_s == pytest.approx(
        2 / 125 + 0.01 + 1 / 120 + 0.016
    )
    data = copy.deepcopy(PLAN)
    data["rig"]["force_lag_s"] = 0.0  # a fact of the device, not a setting
    with pytest.raises(PlanError, match=r"plan\.rig\.force_lag_s"):
        parse_plan(data)


def test_the_model_is_the_emulators_stiffest_contact() -> None:
    world = WorldConfig()
    assert world.hertz_k_n_m15 == HERTZ_K_N_PER_M15
    assert world.normal_damping_n_s_m == CONTACT_DAMPING_N_S_PER_M
    # Hertz stiffness grows with the effective radius: the plane's (the dome's own) is the largest.
    centre = np.array([0.0, 0.0, world.dome_radius_m - 1e-3])
    radii = {}
    for kind in SURFACES:
        surface = Surface(kind=kind, top=np.zeros(3), radius_m=WorldConfig(surface=kind).radius_m)
        radii[kind] = surface.contact(
            centre, world.dome_radius_m, np.array([1.0, 0.0, 0.0])
        ).effective_radius_m
    assert max(radii, key=lambda k: radii[k]) == "planar"
    assert radii["planar"] == pytest.approx(world.dome_radius_m)


MODELS = st.builds(
    ApproachModel,
    max_force_n=st.floats(1.0, FORCE_CEILING_N),
    contact_threshold_n=st.floats(0.05, 0.9),
    control_rate_hz=st.floats(50.0, 500.0),
    latency_cycles=st.integers(0, 3),
    decel_mps2=st.floats(0.5, 10.0),
)


@given(model=MODELS, fraction=st.floats(0.0, 1.0))
def test_the_linear_model_bounds_the_hertz_contact(model: ApproachModel, fraction: float) -> None:
    """At or under the ceiling, the emulator's force law ``K d^1.5 + c v`` at the deepest point the
    approach reaches is at most the model's peak, and so at most the force limit."""
    max_force_n, threshold = model.max_force_n, model.contact_threshold_n
    speed = fraction * model.ceiling_mps
    assert model.peak_force_n(model.ceiling_mps) == pytest.approx(max_force_n)
    contact_m = (threshold / HERTZ_K_N_PER_M15) ** (2 / 3)
    hertz = HERTZ_K_N_PER_M15 * (contact_m + model.travel_m(speed)) ** 1.5 + CONTACT_DAMPING_N_S_PER_M * speed
    assert hertz <= model.peak_force_n(speed) * (1 + 1e-9)
    assert model.peak_force_n(speed) <= max_force_n * (1 + 1e-9)
    assert model.delay_s >= (1 + model.latency_cycles) / SLOWEST_CONTROLLER_HZ - 1e-12


def _starved(records: list[CycleRecord], samples: list[WorldSample], result: ExecutionResult) -> str | None:
    """Why a run left the model's premise (each cycle on time, on fresh state, its command acting
    one controller cycle later), or None.

    On a loaded 2-core machine the executor, ur-rtde's receive thread or the rig process can be
    starved for tens of ms: the executor then acts on old state, or the rig steps missed cycles
    with the last command (`sim.rig`), or applies the executor's commands several cycles late. No
    controller can undo that and a real controller is never starved; it is not what the model
    (and the ceiling) is about, so such a run is repeated, as `tests.maneuvers.rigtools.run_on_time`
    does for a starved executor."""
    if result.max_cycle_gap_s > STARVED_S:
        return f"an executor cycle {result.max_cycle_gap_s * 1e3:.0f} ms late"
    feed_ct = np.array([s.controller_time_s for s in samples])
    jump = float(np.diff(feed_ct).max(initial=0.0))
    if jump > STARVED_S:
        return f"the rig stepped {jump * 1e3:.0f} ms unobserved"
    feed_ns = np.array([s.stamp_ns for s in samples])
    stamps = np.array([r.stamp_ns for r in records])
    seen = np.array([r.state.controller_time_s for r in records])
    at = np.searchsorted(feed_ns, stamps, side="right") - 1
    valid = at >= 0
    lag = float((feed_ct[at[valid]] - seen[valid]).max(initial=0.0))
    if lag > STARVED_S:
        return f"the executor acted on state {lag * 1e3:.0f} ms old"
    late = longest = 0  # regulated cycles in a row whose speed is neither of the last two commands
    for k in range(2, len(records)):
        if records[k].phase not in (Phase.SETTLE, Phase.STATIC):
            late = 0
            continue
        speed = records[k].state.tcp_speed[2]
        applied = any(abs(speed - records[k - j].commanded_twist[2]) < 5e-4 for j in (1, 2))
        late = 0 if applied else late + 1
        longest = max(longest, late)
    period_s = 1.0 / SLOWEST_CONTROLLER_HZ
    if longest * period_s > STARVED_S:
        return f"the rig applied the commands up to {longest * period_s * 1e3:.0f} ms late"
    return None


def _approach_peak(pool: SimRigPool, speed_mps: float, attempts: int = 6) -> tuple[float, ExecutionResult]:
    """The true (world-model) peak normal force of one trial approaching at `speed_mps`, and the
    executor's result; repeated while the machine starves the run (`_starved`)."""
    plan = plan_with(speed_mps)  # the dry run accepts it
    (trial,) = plan.trials
    rig = pool.get(surface="planar")  # the stiffest surface, on the slowest (CB3) controller
    spoiled: list[str] = []
    for _ in range(attempts):
        rig.faults.reset()
        records: list[CycleRecord] = []
        with FeedClient(*rig.feed_address) as feed, ur_arm(rig) as arm:
            executor = ManeuverExecutor(arm, plan.rig.executor, on_cycle=records.append)
            started = time.monotonic_ns()
            result = executor.run(trial.profile, trial.target_force_n, start_pose=plan.start_pose(trial))
            samples = feed.history(started)
        assert samples and records, "the world feed or the executor reported nothing"
        peak_n = max(s.normal_force_n for s in samples)
        why = _starved(records, samples, result)
        if why is None:
            return peak_n, result
        spoiled.append(f"{why} (peak {peak_n:.1f} N)")
    raise AssertionError(f"every attempt at {speed_mps:.4f} m/s was starved: {'; '.join(spoiled)}")


@pytest.mark.slow
@settings(max_examples=2, deadline=None, derandomize=True, phases=[Stage.explicit, Stage.generate])
@given(speed_mps=st.floats(0.005, CEILING_MPS))
@example(speed_mps=CEILING_MPS)  # the accepted maximum
@example(speed_mps=0.01)
def test_every_accepted_approach_speed_stays_under_10_n(sim_rig_pool: SimRigPool, speed_mps: float) -> None:
    peak_n, result = _approach_peak(sim_rig_pool, speed_mps)
    assert result.outcome is Outcome.COMPLETED, result.message
    assert peak_n <= FORCE_CEILING_N, f"{speed_mps:.4f} m/s pressed {peak_n:.2f} N"
    assert math.isfinite(result.max_force_n) and result.max_force_n <= FORCE_CEILING_N
