"""Benchmark: normal-force tracking while sliding, per surface and speed, on the simulated rig.

    .venv/bin/python -m bench.force_modes [--quick] [--force-n 5] [--repeats 1]

For each surface (a fresh rig each) and stroke speed, the same asterisk profile (four 15 mm
strokes out and back, primary and oblique) runs three ways through the real ur-rtde client,
regulated on the rig's emulated FT300 (the emulated CB3's own estimate is too coarse, see
`bench/force.py`):

* ``regulated``: the executor as shipped: PID on the normal force, curved-surface height
  feedforward, contact-normal force;
* ``pid only``: the PID alone (no surface model);
* ``fixed height`` (the baseline): approach and settle with the PID, then hold the height reached
  (open loop) for the whole profile.

The figures are the RMS and maximum of (normal force - set-point) over the slide cycles, the
normal force the world's own (`sim.feed`: along the surface normal at the contact, friction has no
part in it) for every mode alike; for the regulated runs the force along the fingertip's axis as
the FT300 measured it is shown too (off a curved surface's apex it mixes in friction, whose sign
flips at each stroke reversal). Medians over the
repeats; the ratio is the median baseline RMS / the median regulated RMS over all cases.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time

import numpy as np

from bench._report import report
from maneuvers.arm import Arm, UrArm, normal_force_n
from maneuvers.executor import CycleRecord, ExecutorConfig, ManeuverExecutor, Outcome
from maneuvers.force import ForceConfig
from maneuvers.paths import AsteriskSpec, Pauses, asterisk
from maneuvers.safety import SafetyLimits
from maneuvers.sensor_arm import SensorArm
from maneuvers.surfaces import surface_model
from schemas.vocabulary import SURFACES, Phase, standard_radius_m
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig, SimRigConfig
from slipkit.devices import open_ft300, sim_ft300_mount, sim_ft300_url

START = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)
SAFETY = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
BASE = ExecutorConfig(safety=SAFETY, force=ForceConfig(approach_speed_mps=0.01), move_speed_mps=0.1)
MODES = ("regulated", "pid only", "fixed height")


def profile_for(speed_mps: float) -> AsteriskSpec:
    pauses = Pauses(before_s=0.3, turn_s=0.1, between_s=0.2, after_s=0.2)
    return AsteriskSpec(speed_mps=speed_mps, stroke_length_m=0.015, accel_mps2=1.0,
                        directions_deg=(0.0, 90.0, 225.0, 315.0), pauses=pauses)  # fmt: skip


def errors_of(records: list[CycleRecord], world: list[WorldSample], force_n: float
              ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Slide-cycle force errors: the world's normal force at the contact (friction excluded), and
    the force along the fingertip's axis the wrist sensor measured."""
    slides = [r for r in records if r.phase is Phase.SLIDE]
    if not slides or not world:
        return np.zeros(0), np.zeros(0)
    stamps = np.array([w.stamp_ns for w in world])
    normal = np.array([w.normal_force_n for w in world])
    i = np.clip(np.searchsorted(stamps, [r.stamp_ns for r in slides]), 0, len(stamps) - 1)
    axis = np.array([normal_force_n(r.state.tcp_pose, r.state.tcp_force) for r in slides])
    return normal[i] - force_n, axis - force_n


def one_run(arm: Arm, feed: FeedClient, surface: str, speed_mps: float, force_n: float, *, mode: str
            ) -> tuple[float, float, float, float]:  # fmt: skip
    """RMS and max error along the surface normal, then along the fingertip axis [N]."""
    config = dataclasses.replace(BASE, hold_height=mode == "fixed height")
    model = surface_model(surface, standard_radius_m(surface), 0.025) if mode == "regulated" else None
    records: list[CycleRecord] = []
    executor = ManeuverExecutor(arm, config, on_cycle=records.append)
    since = time.monotonic_ns()
    result = executor.run(asterisk(profile_for(speed_mps)), force_n, start_pose=START, surface=model)
    if result.outcome is not Outcome.COMPLETED:
        print(f"  note: {surface} {speed_mps} {mode}: {result.message}", file=sys.stderr)
    normal, axis = errors_of(records, feed.history(since), force_n)
    if normal.size == 0:
        return (math.nan,) * 4
    return (float(np.sqrt(np.mean(normal**2))), float(np.abs(normal).max()),
            float(np.sqrt(np.mean(axis**2))), float(np.abs(axis).max()))  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="planar and sphere at 5 and 10 cm/s only")
    parser.add_argument("--force-n", type=float, default=5.0, help="normal-force set-point [N]")
    parser.add_argument("--repeats", type=int, default=1, help="runs per case (medians reported)")
    args = parser.parse_args()
    surfaces = ("planar", "sphere") if args.quick else SURFACES
    speeds = (0.05, 0.10) if args.quick else (0.05, 0.075, 0.10)
    figures: dict[str, float | int | str] = {}
    rms: dict[str, list[float]] = {m: [] for m in MODES}
    started = time.perf_counter()
    header = " ".join(f"{m + ' rms/max N':>22}" for m in MODES)
    print(f"{'surface':<11} {'speed':>6} {header} {'regulated, axis':>22}")
    for surface in surfaces:
        with SimRig(SimRigConfig(surface=surface, lifetime_s=600.0)) as rig, FeedClient(rig.host) as feed:
            ur = UrArm(rig.robot_host)
            ur.connect()
            sensor = open_ft300(sim_ft300_url(rig.ft300_urcap_address), sim_ft300_mount()).open()
            arm = SensorArm(ur, sensor)
            try:
                for speed in speeds:
                    cells = []
                    for mode in MODES:
                        runs = [one_run(arm, feed, surface, speed, args.force_n, mode=mode)
                                for _ in range(args.repeats)]  # fmt: skip
                        med = [statistics.median(x[i] for x in runs) for i in range(4)]
                        rms[mode].append(med[0])
                        key = f"{surface} {speed * 100:g}cm/s {mode}"
                        figures[f"{key} rms N"] = med[0]
                        figures[f"{key} max N"] = med[1]
                        cells.append(f"{med[0]:>10.3f} / {med[1]:<9.3f}")
                        if mode == "regulated":
                            figures[f"{key} axis rms N"] = med[2]
                            figures[f"{key} axis max N"] = med[3]
                            axis_cell = f"{med[2]:>10.3f} / {med[3]:<9.3f}"
                    row = " ".join(f"{c:>22}" for c in cells)
                    print(f"{surface:<11} {speed:>6.3f} {row} {axis_cell:>22}", flush=True)
            finally:
                sensor.close()
                ur.close()
    figures["regulated rms median N"] = statistics.median(rms["regulated"])
    figures["pid only rms median N"] = statistics.median(rms["pid only"])
    figures["fixed height rms median N"] = statistics.median(rms["fixed height"])
    figures["elapsed s"] = round(time.perf_counter() - started, 1)
    ratio = figures["fixed height rms median N"] / figures["regulated rms median N"]  # type: ignore[operator]
    report(
        "force tracking while sliding (simulated rig, ur-rtde 1.6.5)",
        figures,
        ratio=("fixed-height RMS / regulated RMS", float(ratio)),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
