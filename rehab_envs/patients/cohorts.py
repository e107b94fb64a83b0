"""Named, fixed evaluation cohorts: lists of patient seeds disjoint from training.

A patient is ``population.reset(np.random.default_rng(patient_seed), plant, task)``, so a
list of seeds *is* a list of patients for a given population. The seed space is split
by construction (no bookkeeping, no overlap possible)::

    [0, 2**31)                         training: drawn by the env from its generator;
                                       cohort "train" is a fixed list from this range
                                       (e.g. the best-constant baseline search)
    [2**31, 2**31 + 2**30)             cohort "eval" (the evaluation report)
    [2**31 + 2**30, 2**31 + 3·2**29)   cohort "test" (held out for the final result)
    [2**31 + 3·2**29, 2**32)           cohort "val" (model selection during training)

Each cohort's seeds are drawn from a generator keyed by a fixed constant of the cohort,
distinct and in a fixed order, so ``cohort_seeds(name, n)`` is the same on every run and
machine, and a longer cohort extends a shorter one (``cohort_seeds("test", 10)`` is a
prefix of ``cohort_seeds("test", 50)``).
"""
from __future__ import annotations

import numpy as np

TRAIN_SEED_RANGE = (0, 2 ** 31)
#: name -> (low, high, generator key)
COHORTS = {
    "train": (0, 2 ** 31, 0x5EED_7A14),
    "eval": (2 ** 31, 2 ** 31 + 2 ** 30, 0x5EED_E7A1),
    "test": (2 ** 31 + 2 ** 30, 2 ** 31 + 3 * 2 ** 29, 0x5EED_7E57),
    "val": (2 ** 31 + 3 * 2 ** 29, 2 ** 32, 0x5EED_0FA1),
}
#: cohorts whose patients are never trained on
HELD_OUT = ("eval", "test", "val")
MAX_COHORT = 100_000


def cohort_names() -> list[str]:
    return sorted(COHORTS)


def cohort_seeds(name: str, n: int) -> list[int]:
    """The first ``n`` patient seeds of cohort ``name`` (distinct, reproducible)."""
    if name not in COHORTS:
        raise ValueError(f"unknown cohort {name!r}; allowed: {cohort_names()}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_COHORT:
        raise ValueError(f"cohort size n must be an int in [1, {MAX_COHORT}], got {n!r}")
    lo, hi, key = COHORTS[name]
    rng = np.random.default_rng(np.random.SeedSequence(key))
    seen: set[int] = set()
    out: list[int] = []
    while len(out) < n:   # sequential draws: a longer cohort extends a shorter one
        s = int(rng.integers(lo, hi))
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out


def is_training_seed(seed: int) -> bool:
    return TRAIN_SEED_RANGE[0] <= int(seed) < TRAIN_SEED_RANGE[1]


def cohort_of(seed: int) -> str | None:
    """The held-out cohort whose seed range holds ``seed`` (None for a training seed)."""
    for name in HELD_OUT:
        lo, hi, _ = COHORTS[name]
        if lo <= int(seed) < hi:
            return name
    return None
