"""Reproduction as a question with an answer: is this campaign's rate within a stated margin
of the published one? A non-significant consistency p is not evidence of reproduction (it is
what too few trials give); an equivalence test is: two one-sided score tests (TOST) that the
difference lies above -margin and below +margin. Pure functions over counts (statsmodels)."""

from __future__ import annotations

import math
import warnings

from evo0_eval.stats.common import MIN_N, check_counts

DEFAULT_MARGIN = 0.15
TOST_TEST = "TOST equivalence, two one-sided score tests"


def tost_p(k: int, n: int, k_ref: int, n_ref: int, margin: float = DEFAULT_MARGIN) -> float | None:
    """p of H0: |p - p_ref| >= margin (small p: equivalent within the margin); None below
    MIN_N trials in either arm."""
    check_counts(k, n)
    check_counts(k_ref, n_ref)
    if not 0 < margin < 1:
        raise ValueError(f"margin must be between 0 and 1, not {margin}")
    if min(n, n_ref) < MIN_N:
        return None
    from statsmodels.stats.proportion import tost_proportions_2indep

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(
            tost_proportions_2indep(k, n, k_ref, n_ref, -margin, margin, method="score").pvalue
        )
    return min(max(p, 0.0), 1.0) if math.isfinite(p) else 1.0
