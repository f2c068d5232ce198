"""The detection rule: when a stream of slip probabilities reports a slip.

A slip is reported at the second of two consecutive outputs at or above 0.5, as in the thesis's
robot tests: one output over the threshold is not enough. The rule keeps its state across calls,
so a stream can be fed in batches of any size with the same result.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from schemas.detection import CONSECUTIVE, SLIP_THRESHOLD

RULE_TEXT = f"slip once {CONSECUTIVE} consecutive outputs are >= {SLIP_THRESHOLD:g}"


class ConsecutiveRule:
    """`count` consecutive probabilities >= `threshold` (the last of them is the first slip)."""

    def __init__(self, threshold: float = SLIP_THRESHOLD, count: int = CONSECUTIVE) -> None:
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        self.threshold = threshold
        self.count = count
        self._run = 0  # consecutive outputs at or above the threshold so far

    def reset(self) -> None:
        """Forget the outputs so far (a new trial)."""
        self._run = 0

    def apply(self, probability: npt.NDArray[np.float32]) -> npt.NDArray[np.bool_]:
        """Slip or not after each output, in order."""
        above = np.asarray(probability) >= self.threshold
        # Length of the run of True ending at each row, continuing the run from the last call.
        run = np.empty(above.size, dtype=np.int64)
        current = self._run
        for i, hit in enumerate(above.tolist()):  # a live batch is a handful of rows
            current = current + 1 if hit else 0
            run[i] = current
        self._run = current
        out: npt.NDArray[np.bool_] = run >= self.count
        return out
