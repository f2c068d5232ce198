"""Benchmark of `recorder.replay`: how well a paced replay keeps time, how fast an unpaced one runs.

    .venv/bin/python -m bench.replay                 # a 20 s trial
    .venv/bin/python -m bench.replay --seconds 60 --repeats 5

Records one trial on the simulated rig (the arm sliding back and forth, as `bench.record` does:
a trial with raw streams, calibration and a live /sync/sample; the synthetic builder's trials
carry no /robot/state to replay), then, on it:

* `--rate 1`: p50/p99 |interval between ticks - 10 ms| (target p99 <= 1 ms), late ticks, and
  whether the consumer got the recorded /sync/sample rows;
* `--rate max`: pace in recorded seconds per wall second, reading the trial included (target
  >= 100x real time), median over repeats, with a consumer taking every batch;
* baseline, same run: `recorder.trialreplay.replay_trial` re-synchronising the trial into a new
  file (reading, encoding and writing it), median pace over repeats; and their ratio;
* the machine's own timekeeping, same run: the tick interval error of an empty loop sleeping to
  the same 100 Hz absolute deadlines (`--idle-seconds`), which bounds what any paced loop can
  reach on it now (a loaded 2-core machine delays every wake-up by milliseconds).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench._report import report
from bench.record import record
from recorder.clock import MonotonicClock
from recorder.replay import replay_trials
from recorder.sync import SyncBatch
from recorder.trialreplay import replay_trial
from schemas import topics
from schemas.trial import TrialReader


class Count:
    """A consumer that takes every batch and counts its samples."""

    def __init__(self) -> None:
        self.samples = 0
        self.stamps: list[int] = []

    def on_sync_batch(self, batch: SyncBatch) -> None:
        self.samples += len(batch)
        self.stamps.extend(batch.stamp_ns.tolist())


def recorded_stamps(path: Path) -> list[int]:
    with TrialReader(path) as reader:
        stamps: list[int] = reader.frame(topics.SYNC_SAMPLE)["stamp_ns"].to_list()
    return stamps


def idle_loop_errors_ms(seconds: float, period_ns: int = 10_000_000) -> tuple[float, float]:
    """p50, p99 |interval between wake-ups - period| of a loop doing nothing but sleep to deadlines."""
    clock = MonotonicClock()
    t0 = clock.now_ns()
    wakes = []
    for k in range(1, max(2, int(seconds * 1e9 / period_ns))):
        clock.sleep_until(t0 + k * period_ns)
        wakes.append(clock.now_ns())
    errors = np.abs(np.diff(np.asarray(wakes, dtype=np.int64)) - period_ns)
    return float(np.percentile(errors, 50)) / 1e6, float(np.percentile(errors, 99)) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="trial length (default 20)")
    parser.add_argument("--repeats", type=int, default=5, help="runs of each unpaced replay (default 5)")
    parser.add_argument(
        "--idle-seconds", type=float, default=5.0, help="length of the empty-loop baseline (default 5)"
    )
    args = parser.parse_args()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        trial = record(args.seconds, out, "cb3")[0].path
        truth = recorded_stamps(trial)

        # warm-up (imports, the typestore, first-use allocations), not measured
        replay_trials([trial], rate=None)
        replay_trial(trial, out, trial_id="warm-up").path.unlink()
        max_paces, virtual_s = [], 0.0
        for _ in range(max(1, args.repeats)):
            count = Count()
            stats = replay_trials([trial], rate=None, consumers=[count])
            assert count.samples == stats.samples == len(truth)
            max_paces.append(stats.pace)
            virtual_s = stats.virtual_s

        baseline_paces = []
        for k in range(max(1, args.repeats)):
            started = time.perf_counter()
            written = replay_trial(trial, out, trial_id=f"baseline-{k}")
            baseline_paces.append(virtual_s / (time.perf_counter() - started))
            written.path.unlink()

        count = Count()
        paced = replay_trials([trial], rate=1.0, consumers=[count])
        same = count.stamps == truth
        idle_p50, idle_p99 = idle_loop_errors_ms(args.idle_seconds)

    pace_max, pace_baseline = statistics.median(max_paces), statistics.median(baseline_paces)
    report(
        f"replay ({args.seconds:g} s trial, {len(truth)} samples)",
        {
            "load_average": round(load, 2),
            "rate1_tick_error_p50_ms": round(paced.tick_error_p50_ms or 0.0, 3),
            "rate1_tick_error_p99_ms": round(paced.tick_error_p99_ms or 0.0, 3),
            "rate1_late_ticks": paced.late_ticks,
            "rate1_pace": round(paced.pace, 4),
            "rate1_same_samples": str(same),
            "idle_loop_tick_error_p50_ms": round(idle_p50, 3),
            "idle_loop_tick_error_p99_ms": round(idle_p99, 3),
            "max_pace_x_median": round(pace_max, 1),
            "baseline_replay_trial_pace_x_median": round(pace_baseline, 1),
        },
        ratio=("pace: replay to a consumer / replay_trial writing a file", pace_max / pace_baseline),
        targets={"rate1_tick_error_p99_ms": "<= 1 ms", "max_pace_x_median": ">= 100x"},
    )


if __name__ == "__main__":
    main()
