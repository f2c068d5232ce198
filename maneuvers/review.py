"""Where a campaign stands in its output directory: what is recorded, marked bad, left to record.

What the operator's console shows between trials, and what `slipkit run --next` picks. Read from
the files alone (`maneuvers.campaign.trial_status`: a trial marked bad with `slipkit mark --bad`
is not recorded), so it is true whoever recorded them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from maneuvers.campaign import trial_status
from maneuvers.plan import Plan, TrialSpec


@dataclass(frozen=True, kw_only=True)
class CampaignProgress:
    """A plan's trials by state: counts, and the names in plan order."""

    total: int  # trials in the plan
    recorded_names: tuple[str, ...]  # maneuver completed, not marked bad
    bad_names: tuple[str, ...]  # marked bad, still in OUT/ (to be recorded again: also left)
    left_names: tuple[str, ...]  # every trial not recorded, the bad ones included
    time_left_s: float  # the plan's estimated duration of the trials left, summed [s]

    @property
    def recorded(self) -> int:
        return len(self.recorded_names)

    @property
    def bad(self) -> int:
        return len(self.bad_names)

    @property
    def left(self) -> int:
        return len(self.left_names)

    @property
    def next_name(self) -> str:
        """The trial `next_trial` would record ("" when every one is recorded)."""
        return self.left_names[0] if self.left_names else ""


def campaign_progress(plan: Plan, out_dir: Path) -> CampaignProgress:
    """Where `plan` stands in `out_dir` (each trial's file is read once)."""
    status = {t.name: trial_status(out_dir, t) for t in plan.trials}
    left = [t for t in plan.trials if status[t.name] != "recorded"]
    return CampaignProgress(
        total=len(plan.trials),
        recorded_names=tuple(t.name for t in plan.trials if status[t.name] == "recorded"),
        bad_names=tuple(t.name for t in plan.trials if status[t.name] == "bad"),
        left_names=tuple(t.name for t in left),
        time_left_s=sum(plan.estimate(t).duration_s for t in left),
    )


def next_trial(plan: Plan, out_dir: Path) -> TrialSpec | None:
    """The plan's first trial not recorded in `out_dir` (None: every one is)."""
    return next((t for t in plan.trials if trial_status(out_dir, t) != "recorded"), None)


__all__ = ["CampaignProgress", "campaign_progress", "next_trial"]
