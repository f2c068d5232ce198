"""Process-wide interpreter settings a real-time loop needs, applied while it runs, then restored.

* The GIL switch interval: CPython hands the GIL over every 5 ms by default, too coarse for
  stamping 100-500 Hz streams from several threads.
* The cyclic garbage collector: a full collection walks every object of the process with the
  GIL held; in a process holding a few million objects (a notebook with data loaded, a test
  run) that is a 40-100 ms pause, long enough to lose robot packets and TakkTile frames or to
  leave the arm on a stale speed command. A `gc.freeze()` after one collection at start moves
  everything that exists into a permanent generation, so collections while the loop runs only
  walk what it allocates.

The settings are process-wide, so users nest (a recording around a maneuver): the first
`apply()` changes them and the last `restore()` puts them back.
"""

from __future__ import annotations

import gc
import logging
import sys
import threading
import time

log = logging.getLogger(__name__)


class _Process:
    """What the outermost user saved (one per process: the settings are the interpreter's)."""

    lock = threading.Lock()
    users = 0
    saved_interval = 0.0
    frozen = False


class RealtimeSettings:
    """Apply with `apply()`, undo with `restore()` (each at most once per apply; safe unapplied)."""

    def __init__(self, *, switch_interval_s: float | None, freeze_gc: bool) -> None:
        self.switch_interval_s = switch_interval_s
        self.freeze_gc = freeze_gc
        self._applied = False

    def apply(self) -> None:
        with _Process.lock:
            if self._applied:
                return
            self._applied = True
            if _Process.users == 0:
                _Process.saved_interval = sys.getswitchinterval()
            _Process.users += 1
            if self.switch_interval_s is not None:
                sys.setswitchinterval(min(sys.getswitchinterval(), self.switch_interval_s))
            if self.freeze_gc and not _Process.frozen:
                started = time.perf_counter()
                gc.collect()
                gc.freeze()
                _Process.frozen = True
                log.debug(
                    "froze %d objects out of the collector (%.0f ms)",
                    gc.get_freeze_count(),
                    (time.perf_counter() - started) * 1e3,
                )

    def restore(self) -> None:
        with _Process.lock:
            if not self._applied:
                return
            self._applied = False
            _Process.users -= 1
            if _Process.users == 0:
                sys.setswitchinterval(_Process.saved_interval)
                if _Process.frozen:
                    gc.unfreeze()
                    _Process.frozen = False
