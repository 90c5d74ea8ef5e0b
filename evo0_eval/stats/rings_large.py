"""Ring-score statistics straight from a histogram, for cells too large to bootstrap.

The bootstrap in `stats.rings` (BCa needs a jackknife, O(n^2)) is right for the paper's
15-trial cells but takes seconds above ~1,000 trials per arm. There the mean is close to
normal, so t intervals (scipy: one-sample t for the mean, Welch for the difference) are
honest; the comparison keeps Brunner-Munzel (scipy, O(n log n)) and says when it falls back.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

from evo0_eval.stats.common import MIN_N, Comparison, insufficient
from evo0_eval.stats.rings import ALL_EQUAL_TEST, BM_TEST

BOOTSTRAP_MAX_N = 1000
"""Per-arm trials up to which ring intervals are bootstrapped: the bootstrap's cost grows
with n, and above this a histogram serves as well (timings in docs/performance.md)."""

WELCH_TEST = "welch t-test two-sided (asymptotic; brunner-munzel undefined)"


def _expand(hist: Mapping[int, int]) -> Any:
    import numpy as np

    scores = sorted(hist)
    return np.repeat(np.array(scores, dtype=float), [hist[v] for v in scores])


def mean_ci(hist: Mapping[int, int], alpha: float = 0.05) -> tuple[float, float, float]:
    from scipy.stats import ttest_1samp

    x = _expand(hist)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ci = ttest_1samp(x, 0.0).confidence_interval(1 - alpha)
    return float(x.mean()), float(ci.low), float(ci.high)


def compare(hist1: Mapping[int, int], hist0: Mapping[int, int], alpha: float = 0.05) -> Comparison:
    """Compared (1) vs baseline (0): mean difference with a Welch interval, Brunner-Munzel p."""
    from scipy.stats import brunnermunzel, ttest_ind

    x, y = _expand(hist1), _expand(hist0)
    diff = float(x.mean() - y.mean())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        welch = ttest_ind(x, y, equal_var=False)
        ci = welch.confidence_interval(1 - alpha)
    low, high = float(ci.low), float(ci.high)
    if min(x.size, y.size) < MIN_N:
        return Comparison(diff, low, high, None, insufficient())
    if len(set(hist1) | set(hist0)) == 1:
        return Comparison(diff, diff, diff, 1.0, ALL_EQUAL_TEST)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = brunnermunzel(x, y, alternative="two-sided", distribution="t").pvalue
    if math.isfinite(p):
        return Comparison(diff, low, high, float(p), BM_TEST)
    return Comparison(diff, low, high, float(welch.pvalue), WELCH_TEST)
