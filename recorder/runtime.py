"""Process-wide interpreter settings a live recording needs, applied while it runs, then restored.

* The GIL switch interval: CPython hands the GIL over every 5 ms by default, too coarse for
  stamping 100-500 Hz streams from several threads.
* The cyclic garbage collector: a full collection walks every object of the process with the
  GIL held; in a process holding a few million objects (a notebook with data loaded, a test
  run) that is a 50-100 ms pause, long enough to lose robot packets and TakkTile frames. A
  `gc.freeze()` after one collection at start moves everything that exists into a permanent
  generation, so collections during the recording only walk what the recording allocates.
"""

from __future__ import annotations

import gc
import logging
import sys
import time

log = logging.getLogger(__name__)


class RealtimeSettings:
    """Apply with `apply()`, undo with `restore()` (idempotent; safe if never applied)."""

    def __init__(self, *, switch_interval_s: float | None, freeze_gc: bool) -> None:
        self.switch_interval_s = switch_interval_s
        self.freeze_gc = freeze_gc
        self._saved_interval: float | None = None
        self._frozen = False

    def apply(self) -> None:
        if self._saved_interval is None:
            self._saved_interval = sys.getswitchinterval()
            if self.switch_interval_s is not None:
                sys.setswitchinterval(self.switch_interval_s)
        if self.freeze_gc and not self._frozen:
            started = time.perf_counter()
            gc.collect()
            gc.freeze()
            self._frozen = True
            log.debug(
                "froze %d objects out of the collector (%.0f ms)",
                gc.get_freeze_count(),
                (time.perf_counter() - started) * 1e3,
            )

    def restore(self) -> None:
        if self._saved_interval is not None:
            sys.setswitchinterval(self._saved_interval)
            self._saved_interval = None
        if self._frozen:
            gc.unfreeze()
            self._frozen = False
