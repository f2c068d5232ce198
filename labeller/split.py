"""Train/val/test assignment of whole trials, stratified by condition, with held-out conditions.

No trial is ever in two splits. The trials are walked group by group (condition groups sorted,
trials shuffled within each group, seeded) and each goes to the split furthest below its target
share of the windows walked so far: a systematic stratified allocation, so every large group is
spread in the target ratio and the remainders of small groups add up across groups. A split with a non-zero
fraction that ends up empty takes the smallest trial of the most populated split, when that split
can spare one. Held-out trials go to test only; the others are then split between train and val
in the ratio of their fractions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from labeller.config import SPLITS


@dataclass(frozen=True, kw_only=True)
class SplitItem:
    """What the splitter needs to know of a trial."""

    trial_id: str
    group: str
    weight: int  # valid windows (at least 1 is used, so empty trials are spread too)
    held_out: bool = False


def _targets(fractions: tuple[float, float, float], any_held_out: bool) -> list[float]:
    if not any_held_out:
        return list(fractions)
    train, val, _ = fractions
    return [train / (train + val), val / (train + val), 0.0]


def _choose(targets: list[float], total: list[float], size_after: float) -> int:
    best, best_score = 0, -np.inf
    for s, target in enumerate(targets):
        if target <= 0:
            continue
        score = target * size_after - total[s]
        if score > best_score + 1e-9:
            best, best_score = s, score
    return best


def _fill_empty(assignment: dict[str, str], items: Sequence[SplitItem], targets: list[float]) -> None:
    weight = {i.trial_id: max(i.weight, 1) for i in items}
    for s, target in enumerate(targets):
        members = [t for t in sorted(assignment) if assignment[t] == SPLITS[s]]
        if target <= 0 or members:
            continue
        sizes = {name: sum(1 for t in assignment if assignment[t] == name) for name in SPLITS}
        donor = max(SPLITS[:2], key=lambda name: sizes[name])
        if sizes[donor] < 2:
            continue
        candidates = sorted((t for t in assignment if assignment[t] == donor), key=lambda t: (weight[t], t))
        assignment[candidates[0]] = SPLITS[s]


def assign_splits(
    items: Sequence[SplitItem], fractions: tuple[float, float, float], seed: int
) -> dict[str, str]:
    """trial_id -> "train" | "val" | "test"."""
    ids = [item.trial_id for item in items]
    if len(set(ids)) != len(ids):
        raise ValueError("trial ids must be unique")
    targets = _targets(fractions, any(item.held_out for item in items))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5B117]))
    free = sorted((i for i in items if not i.held_out), key=lambda i: i.trial_id)
    by_group: dict[str, list[SplitItem]] = {}
    for item in free:
        by_group.setdefault(item.group, []).append(item)
    assignment: dict[str, str] = {}
    total = [0.0, 0.0, 0.0]
    for name in sorted(by_group):
        members = by_group[name]
        for k in rng.permutation(len(members)):
            item = members[int(k)]
            weight = max(item.weight, 1)
            s = _choose(targets, total, sum(total) + weight)
            assignment[item.trial_id] = SPLITS[s]
            total[s] += weight
    _fill_empty(assignment, free, targets)
    assignment.update({item.trial_id: "test" for item in items if item.held_out})
    return assignment
