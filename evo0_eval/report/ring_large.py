"""Ring-score statistics straight from a histogram, for cells too large to bootstrap.

The bootstrap in `stats_rings` (BCa needs a jackknife, O(n^2)) is right for the paper's
15-trial cells but takes seconds above ~1,000 trials per arm. There the mean is close to
normal, so a t interval (statsmodels, weighted by the histogram) is honest and named as
asymptotic in the output; the comparison keeps Brunner-Munzel (scipy, O(n log n)).
"""

from __future__ import annotations

import math
import warnings

from evo0_eval.report.stats import MIN_N, insufficient
from evo0_eval.report.stats_rings import ALL_EQUAL_TEST, BM_TEST, RingComparison

BOOTSTRAP_MAX_N = 1000
"""Per-arm trials up to which ring intervals are bootstrapped (measured: ~50 ms per
comparison at 1,000 vs 1,000 on the 2-core dev machine, 120 ms at 2,000)."""

T_INTERVAL = "t interval (asymptotic)"
WELCH_TEST = "welch t-test two-sided (asymptotic; brunner-munzel undefined)"


def _stats(hist: dict[int, int]):
    import numpy as np
    from statsmodels.stats.weightstats import DescrStatsW

    scores = np.array(sorted(hist), dtype=float)
    weights = np.array([hist[int(s)] for s in scores], dtype=float)
    return DescrStatsW(scores, weights=weights, ddof=1)


def mean_ci(hist: dict[int, int], alpha: float = 0.05) -> tuple[float, float, float]:
    d = _stats(hist)
    low, high = d.tconfint_mean(alpha=alpha)
    return float(d.mean), float(low), float(high)


def compare(hist1: dict[int, int], hist0: dict[int, int], alpha: float = 0.05) -> RingComparison:
    """Compared (1) vs baseline (0): mean difference with a Welch interval, Brunner-Munzel p."""
    import numpy as np
    from scipy.stats import brunnermunzel
    from statsmodels.stats.weightstats import CompareMeans

    d1, d0 = _stats(hist1), _stats(hist0)
    n1, n0 = int(d1.sum_weights), int(d0.sum_weights)
    diff = float(d1.mean - d0.mean)
    cm = CompareMeans(d1, d0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        low, high = cm.tconfint_diff(alpha=alpha, usevar="unequal")
    if min(n1, n0) < MIN_N:
        return RingComparison(diff, float(low), float(high), None, insufficient())
    if len(set(hist1) | set(hist0)) == 1:
        return RingComparison(diff, diff, diff, 1.0, ALL_EQUAL_TEST)
    x = np.repeat(np.array(sorted(hist1)), [hist1[s] for s in sorted(hist1)])
    y = np.repeat(np.array(sorted(hist0)), [hist0[s] for s in sorted(hist0)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = brunnermunzel(x, y, alternative="two-sided", distribution="t").pvalue
    if math.isfinite(p):
        return RingComparison(diff, float(low), float(high), float(p), BM_TEST)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = cm.ttest_ind(usevar="unequal")[1]
    return RingComparison(diff, float(low), float(high), float(p), WELCH_TEST)
