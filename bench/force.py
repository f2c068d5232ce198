"""Benchmark: the thesis campaign's normal-force tracking, regulated on the FT300 and on the CB3's
own TCP force estimate, in one run, against the simulated world's true contact force.

    .venv/bin/python -m bench.force [--quick] [--plan PLAN.toml]

Every trial of the plan (surface, maneuver, speed, target force) runs twice on the simulated CB3
rig through the real ur-rtde client, with the plan's executor settings:

* ``ft300``: regulated on the emulated FT300 through its URCap port (`maneuvers.sensor_arm`), the
  way `slipkit run --sim` does it;
* ``cb3 tcp``: regulated on the controller's `actual_TCP_force`, which the emulated CB3 makes as
  coarse as UR documents (joint-current estimate: noise, drifting bias, friction while moving).
  The plan's dry run refuses this (`maneuvers.force_sources`); the benchmark runs it anyway to show
  why.

The error is the world's true normal force (`sim.feed`, not what either source measured) minus the
set-point. Per source and target force: over the completed trials, the median of each trial's RMS
and maximum |error| while sliding or rotating (the issue's figure: ≤ 0.3 N RMS on the FT300), and
how many trials completed (a noisy estimate trips the force limit on its noise). The same-metric
comparison is the RMS while in contact (settle, slide, rotate; up to the end, whatever the outcome)
over the trials where both sources made contact; the ratio is its median on the CB3 estimate over
its median on the FT300.
"""

from __future__ import annotations

import argparse
import collections
import math
import statistics
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from bench._report import report
from maneuvers.arm import Arm, UrArm
from maneuvers.executor import CycleRecord, ManeuverExecutor, Outcome
from maneuvers.plan import EXAMPLE_PLANS, Plan, TrialSpec, load_plan
from maneuvers.sensor_arm import SensorArm
from maneuvers.surfaces import surface_model
from schemas.vocabulary import Phase
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig, SimRigConfig
from slipkit.devices import open_ft300, sim_ft300_mount, sim_ft300_url

SOURCES = ("ft300", "cb3 tcp")
PLAN = EXAMPLE_PLANS / "thesis_campaign.toml"
SIM_START_POSE = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)
SLIDING = (Phase.SLIDE, Phase.ROTATE)
IN_CONTACT = (Phase.SETTLE, Phase.SLIDE, Phase.ROTATE)  # regulated on the force, whatever the outcome


def quick(plan: Plan) -> list[TrialSpec]:
    """Planar and sphere, the fastest and slowest stroke and the pendulum, every force."""
    keep = []
    for t in plan.trials:
        speed = getattr(t.maneuver, "speed_mps", None)
        if t.surface.name in ("planar", "sphere") and (speed is None or speed in (0.05, 0.10)):
            keep.append(t)
    return keep


def true_errors(
    history: list[WorldSample], records: list[CycleRecord], target_n: float, phases: tuple[Phase, ...]
) -> np.ndarray:
    """The world's normal force minus the set-point at each cycle in `phases`."""
    cycles = [r.stamp_ns for r in records if r.phase in phases]
    if not history or not cycles:
        return np.zeros(0)
    stamps = np.array([h.stamp_ns for h in history])
    normal = np.array([h.normal_force_n for h in history])
    i = np.clip(np.searchsorted(stamps, cycles), 0, len(stamps) - 1)
    errors: np.ndarray = normal[i] - target_n
    return errors


@contextmanager
def regulated_arm(rig: SimRig, arm: UrArm, source: str) -> Iterator[Arm]:
    if source == "cb3 tcp":
        yield arm
        return
    with open_ft300(sim_ft300_url(rig.ft300_urcap_address), sim_ft300_mount()) as sensor:
        yield SensorArm(arm, sensor)


def run_trial(
    plan: Plan, trial: TrialSpec, arm: Arm, feed: FeedClient
) -> tuple[Outcome, np.ndarray, np.ndarray]:
    """The outcome, the true errors while sliding (completed trials) and while in contact (any)."""
    rig = plan.rig
    model = None
    if rig.surface_feedforward:
        model = surface_model(trial.surface.name, trial.surface.radius_m, rig.fingertip_radius_m)
    records: list[CycleRecord] = []
    executor = ManeuverExecutor(arm, rig.executor, on_cycle=records.append)
    since = time.monotonic_ns()
    start = plan.start_pose(trial) or SIM_START_POSE
    result = executor.run(trial.profile, trial.target_force_n, start_pose=start, surface=model)
    history = feed.history(since)
    sliding = true_errors(history, records, trial.target_force_n, SLIDING)
    contact = true_errors(history, records, trial.target_force_n, IN_CONTACT)
    return result.outcome, sliding if result.outcome is Outcome.COMPLETED else sliding[:0], contact


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2))) if errors.size else math.nan


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="planar and sphere, 5 and 10 cm/s, pendulum")
    parser.add_argument("--plan", type=Path, default=PLAN, help="the campaign (default: the thesis's)")
    args = parser.parse_args()
    plan = load_plan(args.plan)
    trials = quick(plan) if args.quick else list(plan.trials)
    started = time.perf_counter()
    # (source, force) -> per-trial sliding RMS and max |error| (completed trials), outcomes;
    # (source, trial) -> in-contact RMS (any outcome: the same metric for both sources)
    rms: dict[tuple[str, float], list[float]] = collections.defaultdict(list)
    worst: dict[tuple[str, float], list[float]] = collections.defaultdict(list)
    outcomes: dict[tuple[str, float], collections.Counter[str]] = collections.defaultdict(collections.Counter)
    contact: dict[str, dict[str, float]] = collections.defaultdict(dict)
    by_surface: dict[str, list[TrialSpec]] = collections.defaultdict(list)
    for t in trials:
        by_surface[t.surface.name].append(t)
    print(f"{len(trials)} trials x {len(SOURCES)} sources from {args.plan.name}")
    print(f"{'trial':<50} {'source':<8} {'outcome':<12} {'slide rms':>9} {'max':>6} {'contact rms':>11}")
    for surface, group in by_surface.items():
        config = SimRigConfig(surface=surface, controller=plan.rig.sim_controller, lifetime_s=3600.0)
        with SimRig(config) as rig, FeedClient(rig.host) as feed:
            arm = UrArm(rig.robot_host, frequency_hz=plan.rig.executor.control_rate_hz)
            arm.connect()
            try:
                for source in SOURCES:
                    for trial in group:
                        with regulated_arm(rig, arm, source) as regulated:
                            outcome, sliding, in_contact = run_trial(plan, trial, regulated, feed)
                        key = (source, trial.target_force_n)
                        outcomes[key][outcome.value] += 1
                        if sliding.size:
                            rms[key].append(_rms(sliding))
                            worst[key].append(float(np.abs(sliding).max()))
                        contact[trial.name][source] = _rms(in_contact)
                        peak_cell = f"{np.abs(sliding).max():.3f}" if sliding.size else "-"
                        print(f"{trial.name:<50} {source:<8} {outcome.value:<12} {_rms(sliding):>9.3f} "
                              f"{peak_cell:>6} {_rms(in_contact):>11.3f}", flush=True)  # fmt: skip
            finally:
                arm.close()
    figures: dict[str, float | int | str] = {}
    print()
    for source in SOURCES:
        for force in sorted({t.target_force_n for t in trials}):
            key = (source, force)
            done, total = outcomes[key]["completed"], sum(outcomes[key].values())
            med = statistics.median(rms[key]) if rms[key] else math.nan
            peak = statistics.median(worst[key]) if worst[key] else math.nan
            figures[f"{source} {force:g}N sliding median rms N"] = round(med, 4)
            figures[f"{source} {force:g}N sliding median max N"] = round(peak, 4)
            figures[f"{source} {force:g}N completed"] = f"{done}/{total}"
            others = ", ".join(f"{k} {v}" for k, v in outcomes[key].items() if k != "completed")
            print(f"{source:<8} {force:>4g} N: completed {done}/{total}, sliding RMS {med:.3f} N (median), "
                  f"max {peak:.3f} N" + (f"; {others}" if others else ""))  # fmt: skip
    ft_all = [r for (s, _), values in rms.items() if s == "ft300" for r in values]
    figures["ft300 worst trial sliding rms N"] = round(max(ft_all), 4) if ft_all else math.nan
    pairs = [v for v in contact.values() if all(math.isfinite(v.get(s, math.nan)) for s in SOURCES)]
    for source in SOURCES:
        values = [v[source] for v in pairs]
        figures[f"{source} in-contact median rms N"] = (
            round(statistics.median(values), 4) if values else math.nan
        )
    figures["trials with contact on both"] = len(pairs)
    figures["elapsed s"] = round(time.perf_counter() - started, 1)
    ratio = figures["cb3 tcp in-contact median rms N"] / figures["ft300 in-contact median rms N"]  # type: ignore[operator]
    report(
        "normal force on the thesis campaign: FT300 vs the CB3 estimate (simulated rig, true force)",
        figures,
        ratio=("CB3-estimate / FT300 true-force RMS while in contact", float(ratio)),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
