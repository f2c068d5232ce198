"""Benchmark: write and read back N minutes of 100 Hz synchronised samples.

Prints the write time, the file size and the read-to-DataFrame time of the vectorised path and of
the per-message rosbags path, with their ratio (medians over repeats, measured in the same run).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from bench._report import median_time, report
from schemas.reader import TrialReader
from schemas.topics import SYNC_SAMPLE
from sim.synthetic import SyntheticTrial, write_synthetic_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        start = time.perf_counter()
        write_synthetic_trial(path, SyntheticTrial(duration_s=args.minutes * 60))
        write_s = time.perf_counter() - start
        with TrialReader(path) as reader:
            n = reader.frame(SYNC_SAMPLE).height
            fast = median_time(lambda: reader.frame(SYNC_SAMPLE), args.repeats)
            slow = median_time(lambda: reader.frame(SYNC_SAMPLE, vectorised=False), max(1, args.repeats // 2))
            assert reader.frame(SYNC_SAMPLE).equals(reader.frame(SYNC_SAMPLE, vectorised=False))
        size_mb = path.stat().st_size / 1e6
    report(
        "trial_io",
        {
            "samples": n,
            "write s": write_s,
            "write us/sample": write_s / n * 1e6,
            "file MB": size_mb,
            "read vectorised s (median)": fast,
            "read per-message s (median)": slow,
        },
        ratio=("per-message / vectorised read", slow / fast),
        targets={"read vectorised s (median)": "<= 0.2 s for 60 000"},
    )


if __name__ == "__main__":
    main()
