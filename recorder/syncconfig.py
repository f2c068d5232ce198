"""The synchronising loop's configuration: its rate and how frames get their robot state."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

SyncMode = Literal["interpolate", "last"]
SYNC_MODES: tuple[SyncMode, ...] = ("interpolate", "last")
# A frame waiting for its robot bracket is not in the trial file yet: a killed recorder loses it
# on top of the writer's flush interval, so the wait has a ceiling well inside the 0.5 s durability
# budget (docs/trial-format.md).
MAX_WAIT_CEILING_NS = 100_000_000


@dataclass(frozen=True, kw_only=True)
class SyncConfig:
    """The loop's rate and synchronisation policy."""

    rate_hz: float = 100.0
    mode: SyncMode = "interpolate"
    max_wait_ns: int = 40_000_000  # a frame waits at most this long for its later robot bracket
    max_bracket_ns: int = 50_000_000  # brackets further apart span a gap: not interpolated
    max_robot_age_ns: int = 100_000_000  # older robot data is flagged robot_valid = false
    late_tick_ns: int = 2_000_000  # a tick waking later than this after its deadline is late
    history_ns: int = 2_000_000_000  # robot samples kept for interpolation
    diagnostics_period_ns: int = 1_000_000_000  # summary rate of /diagnostics
    # A replay ticks once per this much recorded time: offline, waiting for data costs nothing,
    # and a tick's fixed cost is then shared by ~100 frames (see `recorder.replaygrid.ReplayLoop`).
    replay_tick_ns: int = 1_000_000_000

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"rate_hz must be within (0, 1000] Hz, got {self.rate_hz}")
        if self.mode not in SYNC_MODES:
            raise ValueError(f"sync mode must be one of {', '.join(SYNC_MODES)}, got {self.mode!r}")
        for name in (
            "max_wait_ns",
            "max_bracket_ns",
            "max_robot_age_ns",
            "late_tick_ns",
            "history_ns",
            "diagnostics_period_ns",
            "replay_tick_ns",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.max_wait_ns > MAX_WAIT_CEILING_NS:
            raise ValueError(
                f"max_wait_ns must be <= {MAX_WAIT_CEILING_NS} (100 ms): a frame waiting longer would "
                f"stay out of the file beyond the durability budget, got {self.max_wait_ns}"
            )

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)

    @property
    def replay_stride(self) -> int:
        """Deadlines per replay tick."""
        return max(1, self.replay_tick_ns // self.period_ns)
