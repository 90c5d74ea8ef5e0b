"""Brute force shared by the decide tests: scipy's Boschloo p-values for EVERY table."""

from __future__ import annotations

import warnings
from functools import cache

import numpy as np


@cache
def one_sided(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(p_less, p_greater)[x1, x2] for the table [[x1, x2], [n-x1, n-x2]], straight from scipy."""
    from scipy.stats import boschloo_exact

    less = np.ones((n + 1, n + 1))
    greater = np.ones((n + 1, n + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for x1 in range(n + 1):
            for x2 in range(n + 1):
                table = [[x1, x2], [n - x1, n - x2]]
                less[x1, x2] = boschloo_exact(table, alternative="less").pvalue
                greater[x1, x2] = boschloo_exact(table, alternative="greater").pvalue
    return less, greater


def two_sided_reject(n: int, alpha: float) -> np.ndarray:
    """scipy's two-sided p is clip(2 * min(less, greater)); reject where it is <= alpha."""
    less, greater = one_sided(n)
    return np.clip(2 * np.minimum(less, greater), 0, 1) <= alpha
