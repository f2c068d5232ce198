"""A slip detector's live answers as columns: what `/detector/output` holds, before encoding.

One row per window (the window's last /sync/sample names it). The recorder writes these rows, the
live detector runner makes them and the live view plots them, so the shape lives here, where every
package may meet it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: The detection rule `slip` follows: a slip is reported at the second of two consecutive outputs
#: at or above the threshold (the thesis's robot tests), recorded in the `detector` record.
SLIP_THRESHOLD = 0.5
CONSECUTIVE = 2


@dataclass(frozen=True, slots=True, kw_only=True)
class DetectorOutputRows:
    """Consecutive detector outputs, oldest first."""

    sync_seq: npt.NDArray[np.int64]  # seq of each window's last /sync/sample
    stamp_ns: npt.NDArray[np.int64]  # that sample's stamp_ns (host monotonic)
    probability: npt.NDArray[np.float32]
    slip: npt.NDArray[np.bool_]
    inference_ns: npt.NDArray[np.int64]

    def __post_init__(self) -> None:
        n = self.sync_seq.shape
        if any(a.shape != n for a in (self.stamp_ns, self.probability, self.slip, self.inference_ns)):
            raise ValueError("detector output columns must have one length")

    def __len__(self) -> int:
        return int(self.sync_seq.size)

    @classmethod
    def concatenate(cls, parts: list[DetectorOutputRows]) -> DetectorOutputRows:
        """The rows of `parts` in order (an empty list: no rows)."""
        if len(parts) == 1:
            return parts[0]
        return cls(
            sync_seq=np.concatenate([p.sync_seq for p in parts]) if parts else np.zeros(0, np.int64),
            stamp_ns=np.concatenate([p.stamp_ns for p in parts]) if parts else np.zeros(0, np.int64),
            probability=np.concatenate([p.probability for p in parts]) if parts else np.zeros(0, np.float32),
            slip=np.concatenate([p.slip for p in parts]) if parts else np.zeros(0, np.bool_),
            inference_ns=np.concatenate([p.inference_ns for p in parts]) if parts else np.zeros(0, np.int64),
        )
