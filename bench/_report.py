"""The shared output format of the benchmarks: readable lines plus one machine-readable line.

Each benchmark calls `report(...)` once at the end; `bench/run_all.py` collects the `BENCH-JSON`
lines into one table.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any


def median_time(fn: Callable[[], Any], repeats: int) -> float:
    """Median wall time of `repeats` calls of `fn` (seconds)."""
    times = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100) of values, nearest-rank."""
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    index = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[index]


def report(
    name: str,
    figures: dict[str, float | int | str],
    *,
    ratio: tuple[str, float] | None = None,
    targets: dict[str, str] | None = None,
) -> None:
    """Print the figures of one benchmark, its ratio against the same-run baseline, and the JSON line."""
    print(f"== {name}")
    for key, value in figures.items():
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        target = f"   (target {targets[key]})" if targets and key in targets else ""
        print(f"  {key:<40} {shown}{target}")
    if ratio is not None:
        print(f"  {'ratio: ' + ratio[0]:<40} {ratio[1]:.3g}x")
    payload = {
        "name": name,
        "figures": figures,
        "ratio": list(ratio) if ratio else None,
        "targets": targets or {},
    }
    print("BENCH-JSON " + json.dumps(payload), flush=True)
