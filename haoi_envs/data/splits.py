"""Train / val / test splits by object instance, so test objects never appear in training."""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable

import numpy as np

from haoi_envs.data.schema import SPLITS
from haoi_envs.errors import InvalidArgumentError

DEFAULT_SPLIT_FRACTIONS = (0.8, 0.1, 0.1)
"""Fractions of a category's instances in train, val and test."""


def split_counts(n: int, fractions: tuple[float, float, float] = DEFAULT_SPLIT_FRACTIONS
                 ) -> tuple[int, int, int]:  # fmt: skip
    """How many of n instances go to train, val and test.

    Val and test get ``round(fraction * n)`` each, but at least one each once n >= 3 (and test
    gets one when n == 2), so small builds still have held-out objects; train gets the rest.

    Raises:
        InvalidArgumentError: negative n, or fractions that are negative or do not sum to 1.
    """
    if n < 0:
        raise InvalidArgumentError(f"instance count must be >= 0, got {n}")
    f = tuple(float(x) for x in fractions)
    if len(f) != 3 or min(f) < 0 or not math.isclose(sum(f), 1.0, abs_tol=1e-6):
        raise InvalidArgumentError(
            f"split fractions must be three non-negative numbers (train, val, test) summing to "
            f"1, got {fractions}"
        )
    n_val = round(f[1] * n)
    n_test = round(f[2] * n)
    if n >= 3:
        n_val = max(n_val, 1 if f[1] > 0 else 0)
        n_test = max(n_test, 1 if f[2] > 0 else 0)
    elif n == 2:
        n_val, n_test = 0, 1 if f[2] > 0 else 0
    else:
        n_val, n_test = 0, 0
    n_train = n - n_val - n_test
    if n_train < 1 and n > 0 and f[0] > 0:
        n_train, n_val = 1, max(0, n - 1 - n_test)
    return n_train, n_val, n - n_train - n_val


def assign_splits(
    category: str,
    instances: Iterable[int],
    seed: int,
    fractions: tuple[float, float, float] = DEFAULT_SPLIT_FRACTIONS,
) -> dict[str, list[int]]:
    """Assigns each instance of a category to one split by a seeded shuffle.

    Args:
        category: the category (it seeds the shuffle together with ``seed``).
        instances: the instance indices built.
        seed: the build seed.
        fractions: train, val, test fractions.

    Returns:
        ``{"train": [...], "val": [...], "test": [...]}``, each sorted; together a partition of
        ``instances``.
    """
    inst = sorted({int(i) for i in instances})
    counts = split_counts(len(inst), fractions)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(category.encode())])
    order = [inst[k] for k in rng.permutation(len(inst))]
    out, a = {}, 0
    for name, c in zip(SPLITS, counts, strict=True):
        out[name] = sorted(order[a : a + c])
        a += c
    return out
