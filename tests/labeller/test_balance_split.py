"""Exact class balance, seeded; splits grouped by trial, stratified, with held-out conditions."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from labeller.balance import allocate, balance, select, trial_rng, undersample
from labeller.config import SPLITS, Balance
from labeller.split import SplitItem, assign_splits


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_undersample_is_exact_and_keeps_the_minority() -> None:
    labels = np.array([0] * 70 + [1] * 30)
    keep = undersample(labels, _rng())
    assert Counter(labels[keep].tolist()) == {0: 30, 1: 30}
    assert keep[70:].all()


def test_undersample_is_seeded() -> None:
    labels = np.random.default_rng(3).integers(0, 2, 500)
    first, again = undersample(labels, _rng(1)), undersample(labels, _rng(1))
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, undersample(labels, _rng(2)))


def test_a_missing_class_keeps_nothing() -> None:
    assert not undersample(np.zeros(10, dtype=np.int8), _rng()).any()
    assert not undersample(np.zeros(0, dtype=np.int8), _rng()).any()


def test_none_keeps_everything() -> None:
    labels = np.array([0, 0, 1])
    assert balance(labels, np.zeros(3, dtype=int), Balance.NONE, _rng()).all()


def test_per_condition_balances_every_group() -> None:
    labels = np.array([0] * 10 + [1] * 4 + [0] * 3 + [1] * 9 + [0] * 5)
    groups = np.array([0] * 14 + [1] * 12 + [2] * 5)
    keep = balance(labels, groups, Balance.PER_CONDITION, _rng())
    for g, expected in ((0, 4), (1, 3), (2, 0)):
        kept = labels[keep & (groups == g)]
        assert Counter(kept.tolist()) == ({0: expected, 1: expected} if expected else {})


def test_allocate_equalises_classes_within_each_trials_counts() -> None:
    counts = np.array([[50, 10], [0, 30], [20, 5], [40, 0]])
    kept = allocate(counts, np.zeros(4, dtype=int), Balance.UNDERSAMPLE, _rng())
    assert kept.sum(axis=0).tolist() == [45, 45]
    assert (kept <= counts).all() and kept[:, 1].tolist() == [10, 30, 5, 0]


def test_allocate_per_condition_and_none() -> None:
    counts = np.array([[50, 10], [5, 30], [20, 0], [7, 0]])
    groups = np.array([0, 0, 1, 1])
    kept = allocate(counts, groups, Balance.PER_CONDITION, _rng())
    assert kept[:2].sum(axis=0).tolist() == [40, 40] and kept[2:].sum() == 0
    assert allocate(counts, groups, Balance.NONE, _rng()).tolist() == counts.tolist()


def test_allocate_matches_uniform_undersampling_on_average() -> None:
    # Keeping 30 of 90 no-slip windows uniformly: trial shares are hypergeometric, mean 30 * n / 90.
    counts = np.array([[60, 10], [30, 20]])
    draws = np.array(
        [allocate(counts, np.zeros(2, dtype=int), Balance.UNDERSAMPLE, _rng(s))[0, 0] for s in range(400)]
    )
    assert draws.mean() == pytest.approx(20.0, abs=0.5)


def test_select_picks_exact_counts_reproducibly() -> None:
    labels = np.array([0, 1, 0, 0, 1, 1, 0, 1, 0, 0])
    chosen = select(labels, np.array([3, 4]), trial_rng(0, "t1"))
    assert np.bincount(labels[chosen]).tolist() == [3, 4]
    assert chosen.tolist() == sorted(set(chosen.tolist()))
    assert chosen.tolist() == select(labels, np.array([3, 4]), trial_rng(0, "t1")).tolist()
    with pytest.raises(ValueError, match="cannot keep 7"):
        select(labels, np.array([7, 0]), trial_rng(0, "t1"))


def test_trial_generators_depend_on_seed_and_id_only() -> None:
    def first(seed: int, trial: str) -> float:
        return float(trial_rng(seed, trial).random())

    assert first(0, "a") == first(0, "a")
    assert len({first(0, "a"), first(0, "b"), first(1, "a")}) == 3


def _items(n: int, groups: int, held: set[int] = frozenset()) -> list[SplitItem]:  # type: ignore[assignment]
    return [
        SplitItem(
            trial_id=f"t{i:03d}", group=f"g{i % groups}", weight=900 + (i * 37) % 200, held_out=i in held
        )
        for i in range(n)
    ]


def test_every_trial_is_in_exactly_one_split() -> None:
    items = _items(50, 5)
    assignment = assign_splits(items, (0.8, 0.1, 0.1), seed=0)
    assert sorted(assignment) == sorted(i.trial_id for i in items)
    assert set(assignment.values()) == set(SPLITS)


def test_fractions_are_met_by_windows() -> None:
    items = _items(100, 4)
    assignment = assign_splits(items, (0.7, 0.2, 0.1), seed=0)
    total = sum(i.weight for i in items)
    for split, target in zip(SPLITS, (0.7, 0.2, 0.1), strict=True):
        share = sum(i.weight for i in items if assignment[i.trial_id] == split) / total
        assert share == pytest.approx(target, abs=0.02)


def test_large_groups_are_stratified() -> None:
    items = _items(40, 4)
    assignment = assign_splits(items, (0.8, 0.1, 0.1), seed=0)
    per_group = Counter((i.group, assignment[i.trial_id]) for i in items)
    for g in range(4):
        assert [per_group[(f"g{g}", s)] for s in SPLITS] == [8, 1, 1]


def test_small_datasets_still_fill_every_split() -> None:
    assignment = assign_splits(_items(3, 3), (0.8, 0.1, 0.1), seed=0)
    assert sorted(assignment.values()) == ["test", "train", "val"]


def test_split_is_seeded() -> None:
    items = _items(30, 3)
    assert assign_splits(items, (0.8, 0.1, 0.1), 5) == assign_splits(items, (0.8, 0.1, 0.1), 5)
    assert assign_splits(items, (0.8, 0.1, 0.1), 5) != assign_splits(items, (0.8, 0.1, 0.1), 6)


def test_input_order_does_not_matter() -> None:
    items = _items(30, 3)
    assert assign_splits(items, (0.8, 0.1, 0.1), 1) == assign_splits(items[::-1], (0.8, 0.1, 0.1), 1)


def test_held_out_trials_are_the_test_split() -> None:
    held = {2, 7, 11, 19}
    items = _items(40, 4, held)
    assignment = assign_splits(items, (0.8, 0.1, 0.1), seed=0)
    test = {t for t, s in assignment.items() if s == "test"}
    assert test == {f"t{i:03d}" for i in held}
    others = [i for i in items if not i.held_out]
    train = sum(i.weight for i in others if assignment[i.trial_id] == "train")
    assert train / sum(i.weight for i in others) == pytest.approx(0.8 / 0.9, abs=0.03)
