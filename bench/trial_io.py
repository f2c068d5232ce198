"""Benchmark: write and read back N minutes of 100 Hz synchronised samples.

Prints the write time, the file size and the read-to-DataFrame time of the vectorised path and of
the per-message rosbags path, with their ratio (medians over repeats, measured in the same run).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from schemas.reader import TrialReader
from schemas.topics import SYNC_SAMPLE
from sim.synthetic import SyntheticTrial, write_synthetic_trial


def _median_time(fn: object, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - start)
    return statistics.median(times)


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
            fast = _median_time(lambda: reader.frame(SYNC_SAMPLE), args.repeats)
            slow = _median_time(
                lambda: reader.frame(SYNC_SAMPLE, vectorised=False), max(1, args.repeats // 2)
            )
            assert reader.frame(SYNC_SAMPLE).equals(reader.frame(SYNC_SAMPLE, vectorised=False))
        size_mb = path.stat().st_size / 1e6
    print(f"trial_io: {n} samples ({args.minutes:g} min at 100 Hz)")
    print(f"  write             {write_s:8.3f} s   ({write_s / n * 1e6:.1f} us/sample)")
    print(f"  file size         {size_mb:8.2f} MB  ({size_mb * 1e6 / n:.0f} B/sample)")
    print(f"  read vectorised   {fast:8.3f} s   (median of {args.repeats})")
    print(f"  read per message  {slow:8.3f} s   (rosbags deserialiser)")
    print(f"  ratio             {slow / fast:8.1f} x  (per-message / vectorised)")


if __name__ == "__main__":
    main()
