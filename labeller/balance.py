"""Class balancing of windows by seeded random under-sampling (pure).

`undersample` keeps, for each class, a uniformly random subset the size of the smallest class, so
the classes are exactly equal; `per-condition` does the same within each condition group (a group
lacking a class contributes nothing); `none` keeps everything.

Two equivalent forms: `balance` works on the windows' labels; `allocate` works on per-trial class
counts (a multivariate hypergeometric draw of how many windows each trial keeps per class) and
`select` then picks that many windows within a trial, uniformly. Together they draw exactly the
distribution of `balance`, without ever holding every window of a dataset in memory.
"""

from __future__ import annotations

import hashlib

import numpy as np
import numpy.typing as npt

from labeller.config import Balance

BoolArray = npt.NDArray[np.bool_]


def undersample(labels: npt.NDArray[np.integer], rng: np.random.Generator, n_classes: int = 2) -> BoolArray:
    """A keep-mask with each class 0..n_classes-1 cut to the smallest class's count.

    An absent class has count 0, so then nothing is kept.
    """
    keep = np.zeros(labels.shape[0], dtype=np.bool_)
    members = [np.flatnonzero(labels == c) for c in range(n_classes)]
    smallest = min(m.shape[0] for m in members)
    for m in members:
        chosen = rng.choice(m, size=smallest, replace=False) if smallest < m.shape[0] else m
        keep[chosen] = True
    return keep


def balance(
    labels: npt.NDArray[np.integer],
    groups: npt.NDArray[np.integer],
    mode: Balance,
    rng: np.random.Generator,
) -> BoolArray:
    """The keep-mask of windows with class `labels` and condition `groups` under `mode`."""
    if labels.shape != groups.shape:
        raise ValueError("labels and groups must have the same shape")
    if mode is Balance.NONE:
        return np.ones(labels.shape[0], dtype=np.bool_)
    if mode is Balance.UNDERSAMPLE:
        return undersample(labels, rng)
    keep = np.zeros(labels.shape[0], dtype=np.bool_)
    for group in np.unique(groups):
        members = np.flatnonzero(groups == group)
        keep[members[undersample(labels[members], rng)]] = True
    return keep


def _draw(counts: npt.NDArray[np.int64], size: int, rng: np.random.Generator) -> npt.NDArray[np.int64]:
    """How many of `size` uniform picks without replacement fall in each bin of `counts`."""
    if size >= int(counts.sum()):
        return counts.copy()
    out: npt.NDArray[np.int64] = rng.multivariate_hypergeometric(counts, size).astype(np.int64)
    return out


def _equalise(counts: npt.NDArray[np.int64], rng: np.random.Generator) -> npt.NDArray[np.int64]:
    smallest = int(counts.sum(axis=0).min()) if counts.size else 0
    kept = np.zeros_like(counts)
    for c in range(counts.shape[1]):
        kept[:, c] = _draw(counts[:, c], smallest, rng)
    return kept


def allocate(
    counts: npt.NDArray[np.int64],
    groups: npt.NDArray[np.integer],
    mode: Balance,
    rng: np.random.Generator,
) -> npt.NDArray[np.int64]:
    """Windows to keep per trial and class, from `counts` (trials x classes) and trial `groups`."""
    counts = np.asarray(counts, dtype=np.int64)
    if counts.shape[0] != groups.shape[0]:
        raise ValueError("counts and groups must have one row per trial")
    if mode is Balance.NONE:
        return counts.copy()
    if mode is Balance.UNDERSAMPLE:
        return _equalise(counts, rng)
    kept = np.zeros_like(counts)
    for group in np.unique(groups):
        members = np.flatnonzero(groups == group)
        kept[members] = _equalise(counts[members], rng)
    return kept


def select(
    labels: npt.NDArray[np.integer], kept: npt.NDArray[np.int64], rng: np.random.Generator
) -> npt.NDArray[np.int64]:
    """Ascending indices of `kept[c]` uniformly chosen windows of each class c."""
    chosen = []
    for c, size in enumerate(kept):
        members = np.flatnonzero(labels == c)
        if size > members.shape[0]:
            raise ValueError(f"cannot keep {size} windows of class {c}: only {members.shape[0]}")
        chosen.append(
            members if size == members.shape[0] else rng.choice(members, size=int(size), replace=False)
        )
    out: npt.NDArray[np.int64] = np.sort(np.concatenate(chosen)).astype(np.int64)
    return out


def trial_rng(seed: int, trial_id: str) -> np.random.Generator:
    """A generator for one trial's window selection: depends on the seed and the id only."""
    digest = hashlib.sha256(trial_id.encode("utf-8")).digest()
    words = [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]
    return np.random.default_rng(np.random.SeedSequence([seed, 2, *words]))
