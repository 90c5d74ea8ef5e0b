"""Agreement between two raters who scored the same trials (`evo0-eval review`): Cohen's
kappa for a binary score or one stage, quadratic-weighted kappa for ring scores (a ring off
by two is worse than one off by one), each with its asymptotic (Wald) interval, clipped to [-1, 1].

The kappa, its standard error and the Wald interval are statsmodels'
(`statsmodels.stats.inter_rater.cohens_kappa`: Cohen 1960; weighted, Cohen 1968 with
Fleiss, Cohen & Everitt's 1969 variance). The contingency table is built over every
category the score allows (rings 0..max), so quadratic weights measure distance in rings,
not in the ranks of the rings that happened to be used. Kappa is undefined when chance
agreement is already certain (both raters gave every trial the same one category): then
`kappa` is None with the reason, never NaN.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Literal

Weights = Literal["none", "quadratic"]


@dataclass(frozen=True)
class Kappa:
    n: int  # trials both raters scored
    agreement: float | None  # share of trials with the same score
    kappa: float | None
    ci_low: float | None
    ci_high: float | None
    weights: Weights
    undefined: str = ""  # why kappa is None


def contingency(
    first: Sequence[Hashable], second: Sequence[Hashable], categories: Sequence[Hashable]
) -> list[list[int]]:
    """Counts of (first's category, second's category), rows and columns in `categories`
    order; a value outside `categories` is a ValueError."""
    if len(first) != len(second):
        raise ValueError("both raters must score the same trials")
    index = {c: i for i, c in enumerate(categories)}
    table = [[0] * len(categories) for _ in categories]
    for a, b in zip(first, second):
        if a not in index or b not in index:
            raise ValueError(f"score {a if a not in index else b!r} is not a category")
        table[index[a]][index[b]] += 1
    return table


def cohen_kappa(
    first: Sequence[Hashable],
    second: Sequence[Hashable],
    categories: Sequence[Hashable],
    *,
    weights: Weights = "none",
    alpha: float = 0.05,
) -> Kappa:
    """Kappa of two raters' scores of the same trials (paired by position)."""
    table = contingency(first, second, categories)
    n = len(first)
    if n == 0:
        return Kappa(0, None, None, None, None, weights, "no trial scored by both raters")
    agree = sum(table[i][i] for i in range(len(categories))) / n
    rows = [sum(r) for r in table]
    cols = [sum(c) for c in zip(*table)]
    if any(r == n and c == n for r, c in zip(rows, cols)):
        return Kappa(
            n, agree, None, None, None, weights, "both raters gave every trial one same score"
        )
    import numpy as np
    from scipy.stats import norm
    from statsmodels.stats.inter_rater import cohens_kappa as sm_kappa

    wt = "quadratic" if weights == "quadratic" else None
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a negative variance: no interval
        res = sm_kappa(np.array(table), wt=wt)
    k, se = float(res["kappa"]), float(res["std_kappa"])
    if not math.isfinite(se):
        return Kappa(n, agree, k, None, None, weights)
    half = float(norm.isf(alpha / 2)) * se  # statsmodels' Wald interval, at the report's alpha
    return Kappa(n, agree, k, max(-1.0, k - half), min(1.0, k + half), weights)
