"""A process whose live detector hangs in predict: it prints the child's pid, then waits to be
killed (`test_live.py` kills it and checks the child does not outlive it)."""

from __future__ import annotations

import time

import numpy as np

from detectors.live import LiveDetector
from tests.detectors import plugins
from tests.detectors.test_live import stream, ticks


def main() -> None:
    live = LiveDetector(plugins.HangingDetector()).start()
    live.begin()
    for batch in ticks(stream(200)):
        live.offer(batch)
        live.drain()
        time.sleep(0.002)
    assert live.failure is None and live.pending > 0 and np.isfinite(live.pending)
    print(f"PID {live.pid}", flush=True)
    time.sleep(600)


if __name__ == "__main__":
    main()
