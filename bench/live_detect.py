"""Benchmark: what a live detector costs the recording loop, per tick, and how late it answers.

A recorder-like loop on absolute 100 Hz deadlines hands one `/sync/sample` per tick to the
recorder's own sink (`recorder.trialsink.TrialSink`, writing a real trial file), once with a live
detector beside it (`detectors.live.LiveDetector` in its child process, fed by
`recorder.sidecar.SideFeed` as `RecordingSession` does) and once without: the baseline, measured in
the same run. It reports
the sink's cost per tick with and without the detector (mean, median, p99; the sink writes every
fifth tick, so the mean is the fair figure), their ratio, the loop's
lateness, the share of windows answered, and how many ticks after its sample an answer was
written (the trial's log time minus header stamp).

    python -m bench.live_detect [--seconds 10] [--window 100] [--predict-ms 0.5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from bench._report import percentile, report
from detectors.base import DetectorIdentity, DetectorInput
from detectors.live import LiveDetector
from recorder.history import RobotRows
from recorder.sidecar import SideFeed
from recorder.sync import SyncBatch
from recorder.trialsink import TrialSink
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from schemas.writer import TrialWriter

F32 = npt.NDArray[np.float32]
PERIOD_NS = 10_000_000


class BusyDetector:
    """A stand-in detector: the mean trend of each window, after `predict_ms` of busy CPU."""

    def __init__(self, window: int, predict_ms: float) -> None:
        self.window = window
        self.predict_ms = predict_ms

    @property
    def input(self) -> DetectorInput:
        return DetectorInput(window=self.window)

    @property
    def identity(self) -> DetectorIdentity:
        return DetectorIdentity(
            name="bench.live_detect:BusyDetector", details={"predict_ms": str(self.predict_ms)}
        )

    def predict(self, windows: F32) -> F32:
        end = time.perf_counter() + self.predict_ms / 1000
        while time.perf_counter() < end:
            pass
        change = windows[:, -1, :].sum(axis=1) - windows[:, 0, :].sum(axis=1)
        out: F32 = (1 / (1 + np.exp(-change / 10))).astype(np.float32)
        return out


def batch(k: int, stamp_ns: int, rng: np.random.Generator) -> SyncBatch:
    """One tick's /sync/sample: six barometers of noise and a robot at rest."""
    six = np.zeros((1, 6))
    robot = RobotRows(
        valid=np.ones(1, np.bool_), seq=np.array([k]), age_ns=np.zeros(1, np.int64),
        skew_ns=np.zeros(1, np.int64), bracketed=np.ones(1, np.bool_), tcp_pose=six, tcp_speed=six,
        tcp_force=six,
    )  # fmt: skip
    counts = rng.normal(0, 3, (1, 6))
    return SyncBatch(
        seq=np.array([k]), takktile_seq=np.array([k]), stamp_ns=np.array([stamp_ns]), mode="interpolate",
        robot=robot, pressure_kpa=counts / 10, pressure_zeroed_kpa=counts / 10,
        pressure_zeroed_counts=counts, temperature_c=six + 25,
    )  # fmt: skip


def paced(path: Path, seconds: float, live: LiveDetector | None) -> tuple[list[float], list[float]]:
    """Per-tick sink cost and lateness [ns] of a 100 Hz loop writing `path`."""
    rng = np.random.default_rng(16)
    costs: list[float] = []
    late: list[float] = []
    with TrialWriter(path, trial=TrialInfo(trial_id=path.stem)) as writer:
        side = None

        def feed(sync: SyncBatch) -> None:  # what RecordingSession does with each tick's batch
            if side is None:
                return
            rows, entries = side.tick(sync)
            if entries:
                sink.on_diagnostics(side.last_stamp_ns, entries)
            if rows is not None:
                sink.add_detector_output(rows, side.last_stamp_ns)

        sink = TrialSink(writer, on_sync_batch=feed)
        if live is not None:
            live.begin()
            side = SideFeed(live)
            sink.expect_detector_output()
        deadline = time.monotonic_ns() + PERIOD_NS
        for k in range(round(seconds * 1e9 / PERIOD_NS)):
            ahead_s = (deadline - time.monotonic_ns()) / 1e9 - 0.001
            if ahead_s > 0:
                time.sleep(ahead_s)
            while time.monotonic_ns() < deadline:
                pass
            now = time.monotonic_ns()
            late.append(float(now - deadline))
            sync = batch(k, now, rng)
            begin = time.perf_counter_ns()
            sink.on_sync_batch(sync)
            sink.end_tick(time.monotonic_ns())
            costs.append(float(time.perf_counter_ns() - begin))
            deadline += PERIOD_NS
        if side is not None:
            rows, _ = side.finish(1.0)
            if rows is not None:
                sink.add_detector_output(rows, side.last_stamp_ns)
        sink.flush()
    return costs, late


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each paced loop [s]")
    parser.add_argument("--window", type=int, default=100, help="the detector's window [samples]")
    parser.add_argument("--predict-ms", type=float, default=0.5, help="the stand-in's CPU per predict")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="slipkit-bench-live-") as tmp:
        folder = Path(tmp)
        paced(folder / "warm-up.mcap", 1.0, None)  # first-use costs (layouts, imports) in neither run
        base_costs, base_late = paced(folder / "without.mcap", args.seconds, None)
        with LiveDetector(BusyDetector(args.window, args.predict_ms)) as live:
            costs, late = paced(folder / "with.mcap", args.seconds, live)
            counters = live.counters()
        with TrialReader(folder / "with.mcap") as reader:
            out = reader.frame(topics.DETECTOR_OUTPUT)
    delay_ticks = (out["log_time_ns"].to_numpy() - out["header_stamp_ns"].to_numpy()) / PERIOD_NS
    mean_with, mean_without = statistics.mean(costs), statistics.mean(base_costs)
    figures: dict[str, float | int | str] = {
        "ticks per loop": len(costs),
        "sink us/tick, without detector (mean)": mean_without / 1e3,
        "sink us/tick, with detector (mean)": mean_with / 1e3,
        "sink us/tick, without detector (median)": statistics.median(base_costs) / 1e3,
        "sink us/tick, with detector (median)": statistics.median(costs) / 1e3,
        "sink us/tick, without detector (p99)": percentile(base_costs, 99) / 1e3,
        "sink us/tick, with detector (p99)": percentile(costs, 99) / 1e3,
        "tick lateness p99 ms, without": percentile(base_late, 99) / 1e6,
        "tick lateness p99 ms, with": percentile(late, 99) / 1e6,
        "windows offered": counters["offered"],
        "windows answered": counters["answered"],
        "windows dropped + unanswered": counters["dropped"] + counters["unanswered"],
        "answer delay p50 [ticks]": float(np.percentile(delay_ticks, 50)),
        "answer delay p99 [ticks]": float(np.percentile(delay_ticks, 99)),
        "predict p99 [us] (child)": counters["predict_p99_us"],
        "offer to answer p50 [ms]": counters["answer_delay_p50_us"] / 1e3,
        "offer to answer p99 [ms]": counters["answer_delay_p99_us"] / 1e3,
    }
    report(
        "live detector",
        figures,
        ratio=("sink cost with / without detector (mean)", mean_with / mean_without),
    )


if __name__ == "__main__":
    main()
