"""Benchmark: write and read back N minutes of 100 Hz synchronised samples.

Prints the write time, the file size and the read-to-DataFrame time (a fresh reader each time,
so no chunk is read from an earlier read's cache) of the vectorised path and of the per-message
rosbags path, with their ratio (medians over repeats, measured in the same run).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import polars as pl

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

        def read(vectorised: bool) -> pl.DataFrame:
            # a fresh reader each time: an open reader keeps the chunks it decompressed
            with TrialReader(path) as reader:
                return reader.frame(SYNC_SAMPLE, vectorised=vectorised)

        n = read(True).height
        fast = median_time(lambda: read(True), args.repeats)
        slow = median_time(lambda: read(False), max(1, args.repeats // 2))
        assert read(True).equals(read(False))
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
