"""Benchmark: a 10-minute 100 Hz trial to .rrd, and the live view's cost per `offer()` call.

Writes a synthetic trial with the TrialWriter (60,000 /sync/sample + 60,000 /maneuver/state), then
times `viewer.save_trial` (read, label, log every stream with `send_columns`, write the .rrd). The
baseline logs the same streams with one `rr.log` per stream per sample for a subset, scaled up to
the whole trial. The live part runs a recorder-like 100 Hz loop (absolute deadlines) that offers
each sample to a LiveView saving to an .rrd (so its worker really logs), recording the cost of
each `offer()` and how late each tick starts, against the same loop without a live view; the
per-call baseline is logging inline with `rr.log`, what the loop would pay without the live view.

    python -m bench.view [--minutes 10] [--repeats 3] [--baseline-samples 2000]
                         [--live-seconds 10] [--live-rate-hz 100]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from bench._report import median_time, percentile, report
from labeller.augment import to_image
from sim.synthetic_maneuver import SCRIPT, messages, script, trial_info, write_trial
from viewer import LiveView, LiveViewConfig, save_trial
from viewer import entities as ent

START_NS = 1_800_000_000_000_000_000


def per_sample_baseline(samples: list[Any], out: Path) -> float:
    """Seconds to log `samples` with one `rr.log` per stream per sample (the naive way)."""
    rec = rr.RecordingStream("slipkit-bench-baseline")
    rec.save(out)
    start = time.perf_counter()
    for k, (at, sync, state) in enumerate(samples):
        rec.set_time(ent.HOST_TIME, timestamp=np.datetime64(at, "ns"))
        rec.set_time(ent.SAMPLE, sequence=k)
        kpa = np.asarray(sync.pressure_zeroed_kpa)
        rec.log(ent.PRESSURE_KPA, rr.Scalars(kpa))
        rec.log(ent.TAXELS, rr.Tensor(to_image(kpa).astype(np.float32)))
        rec.log(ent.SPEED, rr.Scalars(float(abs(sync.tcp_speed[0]) * 1000)))
        rec.log(ent.OMEGA, rr.Scalars(float(sync.tcp_speed[5])))
        rec.log(ent.FORCE_MEASURED, rr.Scalars(float(sync.tcp_force[2])))
        rec.log(ent.SLIP_SERIES, rr.Scalars(1.0))
        rec.log(ent.TCP, rr.Points3D([sync.tcp_pose[:3]]))
        rec.log(ent.FORCE_TARGET, rr.Scalars(float(state.target_force_n)))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - start


def paced_loop(samples: list[Any], rate_hz: float, view: LiveView | None) -> tuple[list[float], list[float]]:
    """A recorder-like loop on absolute deadlines (sleep, then a 1 ms final spin) offering each sample.

    Returns the ns cost of each offer() and the ns lateness of each tick past its deadline.
    """
    costs: list[float] = []
    late: list[float] = []
    period_ns = round(1e9 / rate_hz)
    deadline = time.perf_counter_ns() + period_ns
    for _, sync, state in samples:
        ahead_s = (deadline - time.perf_counter_ns()) / 1e9 - 0.001
        if ahead_s > 0:
            time.sleep(ahead_s)
        while time.perf_counter_ns() < deadline:
            pass
        late.append(float(time.perf_counter_ns() - deadline))
        if view is not None:
            begin = time.perf_counter_ns()
            view.offer(sync)
            costs.append(float(time.perf_counter_ns() - begin))
            view.offer_state(state)
        deadline += period_ns
    return costs, late


def live_run(
    seconds: float, rate_hz: float, folder: Path
) -> tuple[list[float], list[float], list[float], LiveView]:
    """offer() costs and tick lateness with a LiveView saving to an .rrd, and lateness without one."""
    n = round(seconds * rate_hz)
    repeats = max(1, n // sum(count for _, count, *_ in SCRIPT) + 1)
    samples = list(messages(script(repeats), START_NS))[:n]
    _, late_without = paced_loop(samples, rate_hz, None)
    view = LiveView(LiveViewConfig(sink="save", save_path=folder / "live.rrd", trial=trial_info("bench")))
    view.start()
    view.wait_ready(5.0)
    for _, sync, state in samples[:10]:  # warm up: the sink is open and the first batch logged
        view.offer(sync)
        view.offer_state(state)
    time.sleep(1.0)
    costs, late_with = paced_loop(samples, rate_hz, view)
    view.stop(timeout_s=30.0)
    return costs, late_with, late_without, view


def inline_log_cost(samples: list[Any], folder: Path) -> float:
    """Per-sample seconds of logging inline with rr.log (the live view's baseline)."""
    return per_sample_baseline(samples, folder / "inline.rrd") / len(samples)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--minutes", type=float, default=10.0, help="trial length [min] (default 10)")
    parser.add_argument("--repeats", type=int, default=3, help="timed conversions (median)")
    parser.add_argument("--baseline-samples", type=int, default=2000, help="samples logged per rr.log")
    parser.add_argument("--live-seconds", type=float, default=10.0, help="duration of each paced loop [s]")
    parser.add_argument("--live-rate-hz", type=float, default=100.0, help="loop rate [Hz] (default 100)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="slipkit-bench-view-") as tmp:
        folder = Path(tmp)
        per_script = sum(n for _, n, *_ in SCRIPT)
        repeats = max(1, round(args.minutes * 60 * 100 / per_script))
        trial = folder / "ten_minutes.mcap"
        begin = time.perf_counter()
        samples_n = write_trial(trial, repeats=repeats).samples
        write_s = time.perf_counter() - begin

        out = folder / "ten_minutes.rrd"
        save_s = median_time(lambda: save_trial(trial, out), args.repeats)
        rrd_mib = out.stat().st_size / 2**20

        subset = list(messages(script(max(1, args.baseline_samples // per_script + 1)), START_NS))
        subset = subset[: args.baseline_samples]
        baseline_subset_s = per_sample_baseline(subset, folder / "baseline.rrd")
        baseline_s = baseline_subset_s * samples_n / len(subset)

        costs, late_with, late_without, view = live_run(args.live_seconds, args.live_rate_hz, folder)
        inline_s = inline_log_cost(subset[:500], folder)
        offer_median_s = statistics.median(costs) / 1e9

    report(
        "view",
        {
            "trial samples": samples_n,
            "trial write s (setup)": write_s,
            "trial -> .rrd s (median)": save_s,
            ".rrd MiB": rrd_mib,
            "per-sample rr.log s (scaled from subset)": baseline_s,
            "offer() median us": offer_median_s * 1e6,
            "offer() p99 us": percentile(costs, 99) / 1e3,
            "offer() max us": max(costs) / 1e3,
            "offers": len(costs),
            "tick lateness p99 us, live view": percentile(late_with, 99) / 1e3,
            "tick lateness p99 us, no live view": percentile(late_without, 99) / 1e3,
            "tick lateness max us, live view": max(late_with) / 1e3,
            "tick lateness max us, no live view": max(late_without) / 1e3,
            "live dropped": view.dropped,
            "live sent": view.sent,
            "inline rr.log per sample us (baseline)": inline_s * 1e6,
            "inline rr.log / offer() median (x)": inline_s / offer_median_s,
        },
        ratio=("per-sample rr.log / send_columns (trial -> .rrd)", baseline_s / save_s),
        targets={"trial -> .rrd s (median)": "≤ 1 s", "offer() p99 us": "≪ 10 ms period"},
    )


if __name__ == "__main__":
    main()
