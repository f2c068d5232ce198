"""Benchmark: the cost of driving the arm from a supervised child process (`maneuvers.arm_link`).

    .venv/bin/python -m bench.arm_link [--repeats 3]

The same short asterisk maneuver runs on the simulated rig (CB3, 125 Hz) through the executor,
alternately with ur-rtde in this process (`UrArm`, the baseline) and in the arm process the CLI
uses (`ArmLink`). Figures, medians over the repeats: the p99 of the speed-control cycle period
and of its jitter around 8 ms, late cycles (over two periods), the RMS normal-force error while
sliding, and the CPU seconds per second of maneuver of this process plus the arm process. The
ratio is the link's p99 cycle period over the baseline's (1.0: the link costs the loop nothing).
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import time

import numpy as np

from bench._report import percentile, report
from maneuvers.arm import UrArm
from maneuvers.arm_link import ArmLink, ArmLinkConfig
from maneuvers.executor import CycleRecord, ExecutorConfig, ManeuverExecutor, Outcome
from maneuvers.force import ForceConfig
from maneuvers.paths import AsteriskSpec, Pauses, asterisk
from maneuvers.safety import SafetyLimits
from schemas.vocabulary import Phase
from sim.launcher import SimRig, SimRigConfig

START = (0.40, -0.30, 0.205, math.pi, 0.0, 0.0)
SAFETY = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
CONFIG = ExecutorConfig(safety=SAFETY, force=ForceConfig(approach_speed_mps=0.01), move_speed_mps=0.1)
PAUSES = Pauses(before_s=0.3, turn_s=0.1, between_s=0.2, after_s=0.2)
PROFILE = asterisk(
    AsteriskSpec(
        speed_mps=0.05,
        stroke_length_m=0.015,
        accel_mps2=1.0,
        directions_deg=(0.0, 90.0, 225.0),
        pauses=PAUSES,
    )
)
FORCE_N = 5.0


def cpu_s() -> float:
    """CPU seconds of this process and its finished children (the arm process, once closed)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def one_run(kind: str, host: str) -> dict[str, float] | None:
    """The figures of one maneuver, or None if it ended early (a starved loop on a busy machine)."""
    records: list[CycleRecord] = []
    arm: UrArm | ArmLink = UrArm(host) if kind == "in-process" else ArmLink(ArmLinkConfig(host=host))
    cpu0 = cpu_s()
    arm.connect()
    try:
        started = time.perf_counter()
        result = ManeuverExecutor(arm, CONFIG, on_cycle=records.append).run(
            PROFILE, FORCE_N, start_pose=START
        )
        elapsed = time.perf_counter() - started
    finally:
        arm.close()
    cpu = cpu_s() - cpu0
    if result.outcome is not Outcome.COMPLETED:
        print(f"{kind}: the maneuver ended early: {result.message}")
        return None
    regulated = [r for r in records if r.phase in (Phase.STATIC, Phase.SLIDE)]
    periods_ms = np.diff([r.stamp_ns for r in regulated]) / 1e6
    slide = np.array([r.measured_force_n for r in records if r.phase is Phase.SLIDE])
    return {
        "p99_period_ms": percentile(periods_ms.tolist(), 99),
        "p99_jitter_ms": percentile(np.abs(periods_ms - 8.0).tolist(), 99),
        "late_cycles": float(result.late_cycles),
        "force_rms_n": float(np.sqrt(np.mean((slide - FORCE_N) ** 2))),
        "cpu_per_s": cpu / elapsed,
    }


def median_of(runs: list[dict[str, float]], key: str) -> float:
    return statistics.median(run[key] for run in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    kinds = ("in-process", "arm link")
    runs: dict[str, list[dict[str, float]]] = {kind: [] for kind in kinds}
    ended_early = dict.fromkeys(kinds, 0)
    with SimRig(SimRigConfig(lifetime_s=900)) as rig:
        for _ in range(args.repeats):
            for kind in kinds:  # alternated, so a noisy moment hurts both alike
                for _attempt in range(3):
                    rig.faults.reset()
                    run = one_run(kind, rig.robot_host)
                    if run is not None:
                        runs[kind].append(run)
                        break
                    ended_early[kind] += 1
    if not all(runs.values()):
        raise SystemExit("error: no maneuver completed for one of the arms; the machine is too busy")
    figures: dict[str, float | int | str] = {}
    for kind in kinds:
        tag = kind.replace(" ", "_").replace("-", "_")
        for key in ("p99_period_ms", "p99_jitter_ms", "late_cycles", "force_rms_n", "cpu_per_s"):
            figures[f"{tag}_{key}"] = round(median_of(runs[kind], key), 3)
        print(
            f"{kind:>10}: cycle p99 {figures[f'{tag}_p99_period_ms']} ms, jitter p99 "
            f"{figures[f'{tag}_p99_jitter_ms']} ms, late {figures[f'{tag}_late_cycles']}, force RMS "
            f"{figures[f'{tag}_force_rms_n']} N, CPU {figures[f'{tag}_cpu_per_s']} s/s"
        )
        figures[f"{tag}_ended_early"] = ended_early[kind]
    ratio = median_of(runs["arm link"], "p99_period_ms") / median_of(runs["in-process"], "p99_period_ms")
    report("arm_link", figures, ratio=("link p99 cycle period / in-process", ratio))


if __name__ == "__main__":
    main()
